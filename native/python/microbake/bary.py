"""Read, build and validate ``.bary`` files (version 100).

The parsing and validation run in the native core (``shared/spec/bary.md`` describes the
rules); this module turns its findings into numpy views of the file's bytes, without
copying, and builds files from numpy arrays.

>>> f = bary.open("disp.bary")            # raises BaryError when NVIDIA's rules reject it
>>> f.values_info.format, f.values[:4]    # typed numpy view of the Values payload
>>> bary.validate(path_or_bytes)          # every problem, NVIDIA's rules and the strict ones
>>> data = bary.build(values=..., groups=..., triangles=..., ...)   # deterministic bytes
"""

from __future__ import annotations

import builtins
import dataclasses
import enum
import os
from collections.abc import Iterable, Mapping
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from microbake import _native
from microbake.errors import InputError

__all__ = [
    "GROUP_DTYPE",
    "GROUP_HISTOGRAM_DTYPE",
    "GROUP_MIP_DTYPE",
    "HISTOGRAM_ENTRY_DTYPE",
    "MESH_GROUP_DTYPE",
    "TRIANGLE_DTYPE",
    "TRIANGLE_MIP_DTYPE",
    "BaryError",
    "BaryFile",
    "BlockFormatDispC1",
    "BlockFormatOpaC1",
    "ElementInfo",
    "Format",
    "Problem",
    "Property",
    "StdProperty",
    "ValueFrequency",
    "ValueLayout",
    "ValuesInfo",
    "build",
    "format_uuid",
    "from_bytes",
    "open",
    "summary",
    "validate",
]

Uuid = tuple[int, int, int, int]
Source = bytes | bytearray | memoryview | str | os.PathLike[str]


class Format(enum.IntEnum):
    """Value and element formats (VkFormat numbers)."""

    UNDEFINED = 0
    R8_UNORM = 9
    R8_UINT = 13
    R16_UNORM = 70
    R16_UINT = 74
    R16_SINT = 75
    RG16_SFLOAT = 83
    RGB16_SFLOAT = 90
    RGBA16_SFLOAT = 97
    R32_UINT = 98
    R32_SINT = 99
    R32_SFLOAT = 100
    RG32_SFLOAT = 103
    RGB32_SFLOAT = 106
    RGBA32_SFLOAT = 109
    OPAC1_RX_UINT_BLOCK = 1000396000
    DISPC1_R11_UNORM_BLOCK = 1000397000
    R11_UNORM_PACK16 = 1000397001
    R11_UNORM_PACKED_ALIGN32 = 1000397002


class ValueLayout(enum.IntEnum):
    UNDEFINED = 0
    UMAJOR = 1
    BIRD_CURVE = 2


class ValueFrequency(enum.IntEnum):
    UNDEFINED = 0
    PER_VERTEX = 1
    PER_TRIANGLE = 2


class BlockFormatDispC1(enum.IntEnum):
    LVL3_PACK512 = 1
    LVL4_PACK1024 = 2
    LVL5_PACK1024 = 3


class BlockFormatOpaC1(enum.IntEnum):
    R1_UINT_X8 = 1
    R2_UINT_X4 = 2


StdProperty = enum.IntEnum(  # type: ignore[misc]
    "StdProperty", {name: i for i, name in enumerate(_native.STD_PROPERTY_NAMES)}
)
"""The standard properties, by their names in bary.md (``StdProperty.Values`` ...)."""

STD_NAMES: tuple[str, ...] = _native.STD_PROPERTY_NAMES
STD_IDS: dict[str, Uuid] = dict(zip(_native.STD_PROPERTY_NAMES, _native.STD_PROPERTY_IDS, strict=True))
_NAME_BY_ID: dict[Uuid, str] = {v: k for k, v in STD_IDS.items()}

GROUP_DTYPE = np.dtype(
    [
        ("triangle_first", "<u4"),
        ("triangle_count", "<u4"),
        ("value_first", "<u4"),
        ("value_count", "<u4"),
        ("min_subdiv_level", "<u4"),
        ("max_subdiv_level", "<u4"),
        ("float_bias", "<f4", (4,)),
        ("float_scale", "<f4", (4,)),
    ]
)
TRIANGLE_DTYPE = np.dtype([("values_offset", "<u4"), ("subdiv_level", "<u2"), ("block_format", "<u2")])
HISTOGRAM_ENTRY_DTYPE = np.dtype([("count", "<u4"), ("subdiv_level", "<u4"), ("block_format", "<u4")])
GROUP_HISTOGRAM_DTYPE = np.dtype([("entry_first", "<u4"), ("entry_count", "<u4")])
MESH_GROUP_DTYPE = np.dtype(
    [("triangle_first", "<u4"), ("triangle_count", "<u4"), ("vertex_first", "<u4"), ("vertex_count", "<u4")]
)
TRIANGLE_MIP_DTYPE = np.dtype([("mip_offset", "<u4"), ("subdiv_level", "<u4")])
GROUP_MIP_DTYPE = np.dtype([("mip_first", "<u4"), ("mip_count", "<u4")])

_ARRAY_DTYPES: dict[str, np.dtype[Any]] = {
    "Groups": GROUP_DTYPE,
    "Triangles": TRIANGLE_DTYPE,
    "HistogramEntries": HISTOGRAM_ENTRY_DTYPE,
    "GroupHistograms": GROUP_HISTOGRAM_DTYPE,
    "MeshGroups": MESH_GROUP_DTYPE,
    "MeshHistogramEntries": HISTOGRAM_ENTRY_DTYPE,
    "MeshGroupHistograms": GROUP_HISTOGRAM_DTYPE,
    "TriangleUncompressedMips": TRIANGLE_MIP_DTYPE,
    "GroupUncompressedMips": GROUP_MIP_DTYPE,
}

# numpy element type and component count of each format; block formats are raw bytes.
_FORMAT_DTYPES: dict[int, tuple[str, int]] = {
    Format.R8_UNORM: ("<u1", 1),
    Format.R8_UINT: ("<u1", 1),
    Format.R16_UNORM: ("<u2", 1),
    Format.R16_UINT: ("<u2", 1),
    Format.R16_SINT: ("<i2", 1),
    Format.RG16_SFLOAT: ("<f2", 2),
    Format.RGB16_SFLOAT: ("<f2", 3),
    Format.RGBA16_SFLOAT: ("<f2", 4),
    Format.R32_UINT: ("<u4", 1),
    Format.R32_SINT: ("<i4", 1),
    Format.R32_SFLOAT: ("<f4", 1),
    Format.RG32_SFLOAT: ("<f4", 2),
    Format.RGB32_SFLOAT: ("<f4", 3),
    Format.RGBA32_SFLOAT: ("<f4", 4),
    Format.R11_UNORM_PACK16: ("<u2", 1),
    Format.OPAC1_RX_UINT_BLOCK: ("<u1", 1),
    Format.DISPC1_R11_UNORM_BLOCK: ("<u1", 1),
    Format.R11_UNORM_PACKED_ALIGN32: ("<u1", 1),
}


def format_uuid(uuid: Uuid) -> str:
    """``"b44daa04-c9e044d5-9a944de0-cfd8fe35"``: the four u32 words as bary.md writes them."""
    return "-".join(f"{w:08x}" for w in uuid)


def _format_name(value: int) -> str:
    try:
        return Format(value).name
    except ValueError:
        return f"unknown({value})"


@dataclasses.dataclass(frozen=True)
class Problem:
    """One finding of the validator. ``severity`` is ``"error"`` for NVIDIA's rules and
    ``"strict"`` for Microbake's stricter checks (NVIDIA accepts those files)."""

    code: str
    code_id: int
    severity: Literal["error", "strict"]
    property: str | None
    table_index: int | None
    group: int | None
    triangle: int | None
    value: int
    expected: int
    message: str

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def __str__(self) -> str:
        return f"{self.severity}: {self.code}: {self.message}"


class BaryError(InputError):
    """A ``.bary`` file that cannot be used; ``problems`` lists every reason."""

    def __init__(self, message: str, problems: Iterable[Problem] = ()) -> None:
        super().__init__(message)
        self.problems: list[Problem] = list(problems)


@dataclasses.dataclass(frozen=True)
class ValuesInfo:
    format: int
    layout: int
    frequency: int
    count: int
    byte_size: int
    byte_alignment: int

    def to_bytes(self) -> bytes:
        fields = (self.format, self.layout, self.frequency, self.count, self.byte_size, self.byte_alignment)
        return np.array(fields, dtype="<u4").tobytes()


@dataclasses.dataclass(frozen=True)
class ElementInfo:
    format: int
    count: int
    byte_size: int
    byte_alignment: int

    def to_bytes(self) -> bytes:
        fields = (self.format, self.count, self.byte_size, self.byte_alignment)
        return np.array(fields, dtype="<u4").tobytes()


@dataclasses.dataclass(frozen=True)
class Property:
    """One property as stored: its info struct (empty for plain arrays and unknown ids), the
    payload bytes as a read-only uint8 view, and the payload alignment the info declares."""

    id: Uuid
    name: str | None
    info: bytes
    payload: npt.NDArray[np.uint8]
    alignment: int


def _as_array(data: Source) -> npt.NDArray[np.uint8]:
    if isinstance(data, str | os.PathLike):
        with builtins.open(data, "rb") as f:
            data = f.read()
    arr = np.frombuffer(data, dtype=np.uint8)
    return arr


def _problem(t: tuple[int, str, int, int, int, int, int, int, int, str]) -> Problem:
    code_id, code, sev, prop, table_index, group, triangle, value, expected, message = t
    return Problem(
        code=code,
        code_id=code_id,
        severity="error" if sev == 0 else "strict",
        property=STD_NAMES[prop] if prop >= 0 else None,
        table_index=table_index if table_index >= 0 else None,
        group=group if group >= 0 else None,
        triangle=triangle if triangle >= 0 else None,
        value=value,
        expected=expected,
        message=message,
    )


def validate(data: Source) -> list[Problem]:
    """Every problem in the file (a path or its bytes), in the order found. Empty: the file
    passes NVIDIA's rules and the strict checks."""
    _, problems = _native.bary_validate(_as_array(data))
    return [_problem(p) for p in problems]


class BaryFile:
    """A parsed ``.bary`` file: views into one immutable byte buffer."""

    def __init__(self, data: npt.NDArray[np.uint8], layout: Mapping[str, Any], problems: list[Problem]) -> None:
        self._data = data
        self._layout = layout
        self.problems = problems
        spans: Mapping[str, tuple[int, int, int, int, int, int]] = layout["spans"]
        infos: Mapping[str, tuple[int, int, int, int]] = layout["element_info"]
        by_table_index: dict[int, Property] = {}
        for name, (table_index, offset, _length, payload_offset, payload_length, align) in spans.items():
            if table_index < 0:
                continue
            info = bytes(data[offset:payload_offset][: _native.std_property_info_size(StdProperty[name])])
            payload = data[payload_offset : payload_offset + payload_length]
            by_table_index[table_index] = Property(STD_IDS[name], name, info, payload, align)
        for index, (uuid, offset, length, _scheme, std) in enumerate(_native.bary_property_table(data)):
            if std < 0 and offset <= data.size and length <= data.size - offset:
                by_table_index[index] = Property(uuid, None, b"", data[offset : offset + length], 1)
        self.properties: list[Property] = [by_table_index[i] for i in sorted(by_table_index)]
        self._by_name = {p.name: p for p in self.properties if p.name}
        self._element_info = {
            name: ElementInfo(*infos[name])
            for name in self._by_name
            if _native.std_property_info_size(StdProperty[name]) == 16
        }

    # ---- generic access ---------------------------------------------------------------
    @property
    def size(self) -> int:
        return int(self._data.size)

    @property
    def errors(self) -> list[Problem]:
        return [p for p in self.problems if p.severity == "error"]

    def has(self, name: str) -> bool:
        return name in self._by_name

    def get(self, name: str) -> Property | None:
        """The standard property ``name`` ("Values", "Groups", ...), if the file has it."""
        return self._by_name.get(name)

    def element_info(self, name: str) -> ElementInfo | None:
        return self._element_info.get(name)

    def array(self, name: str) -> npt.NDArray[Any] | None:
        """A standard property's payload as a typed numpy view (structured arrays for the
        plain-array properties, the element format for Info16 properties)."""
        p = self._by_name.get(name)
        if p is None:
            return None
        if name in _ARRAY_DTYPES:
            dt = _ARRAY_DTYPES[name]
            return p.payload[: p.payload.size - p.payload.size % dt.itemsize].view(dt)
        if name == "Values":
            vi = self.values_info
            assert vi is not None
            return _typed(p.payload, vi.format, vi.byte_size)
        e = self._element_info[name]
        return _typed(p.payload, e.format, e.byte_size)

    # ---- the standard properties ------------------------------------------------------
    @property
    def values_info(self) -> ValuesInfo | None:
        return ValuesInfo(*self._layout["values_info"]) if "Values" in self._by_name else None

    @property
    def values(self) -> npt.NDArray[Any] | None:
        return self.array("Values")

    @property
    def groups(self) -> npt.NDArray[Any] | None:
        return self.array("Groups")

    @property
    def triangles(self) -> npt.NDArray[Any] | None:
        return self.array("Triangles")

    @property
    def histogram_entries(self) -> npt.NDArray[Any] | None:
        return self.array("HistogramEntries")

    @property
    def group_histograms(self) -> npt.NDArray[Any] | None:
        return self.array("GroupHistograms")

    @property
    def triangle_min_maxs(self) -> npt.NDArray[Any] | None:
        """``(triangles, 2)`` view: min and max per triangle, when present."""
        a = self.array("TriangleMinMaxs")
        return None if a is None else a[: a.shape[0] - a.shape[0] % 2].reshape(-1, 2)

    def to_bytes(self) -> bytes:
        """Serialises the properties again (canonical order, zero padding)."""
        return _serialize(self.properties)


def _typed(payload: npt.NDArray[np.uint8], fmt: int, byte_size: int) -> npt.NDArray[Any]:
    kind = _FORMAT_DTYPES.get(fmt)
    if kind is None:
        return payload
    dt = np.dtype(kind[0])
    if dt.itemsize * kind[1] != byte_size or byte_size == 0:
        return payload
    usable = payload.size - payload.size % byte_size
    arr = payload[:usable].view(dt)
    return arr.reshape(-1, kind[1]) if kind[1] > 1 else arr


def from_bytes(data: bytes | bytearray | memoryview, *, strict: bool = False) -> BaryFile:
    """Parses a file image. Raises :class:`BaryError` when NVIDIA's rules reject it (with
    ``strict``, also on the stricter checks)."""
    arr = np.frombuffer(bytes(data), dtype=np.uint8)
    layout, raw = _native.bary_validate(arr)
    problems = [_problem(p) for p in raw]
    failing = [p for p in problems if strict or p.severity == "error"]
    if failing or not layout["readable"]:
        summary = "; ".join(f"{p.code}: {p.message}" for p in failing[:3])
        more = f" (+{len(failing) - 3} more)" if len(failing) > 3 else ""
        raise BaryError(f"invalid .bary file: {summary}{more}", problems)
    return BaryFile(arr, layout, problems)


def open(path: str | os.PathLike[str], *, strict: bool = False) -> BaryFile:
    """Reads and parses a ``.bary`` file (see :func:`from_bytes`)."""
    with builtins.open(path, "rb") as f:
        return from_bytes(f.read(), strict=strict)


def _u8(data: bytes | npt.NDArray[Any]) -> npt.NDArray[np.uint8]:
    if isinstance(data, np.ndarray):
        return np.ascontiguousarray(data).reshape(-1).view(np.uint8)
    return np.frombuffer(data, dtype=np.uint8)


def _serialize(properties: Iterable[Property]) -> bytes:
    return _native.bary_serialize([(p.id, _u8(p.info), p.alignment, _u8(p.payload)) for p in properties])


def _info16_property(name: str, fmt: int, data: npt.ArrayLike, alignment: int | None = None) -> Property:
    kind = _FORMAT_DTYPES[fmt]
    arr = np.ascontiguousarray(np.asarray(data, dtype=kind[0]))
    byte_size = np.dtype(kind[0]).itemsize * kind[1]
    count = arr.size // kind[1]
    align = alignment or (byte_size if byte_size in (8, 16) else 4)
    info = ElementInfo(fmt, count, byte_size, align).to_bytes()
    return Property(STD_IDS[name], name, info, _u8(arr), align)


def build(
    *,
    values: npt.ArrayLike,
    value_format: int,
    value_layout: int,
    value_frequency: int,
    groups: npt.ArrayLike,
    triangles: npt.ArrayLike,
    value_count: int | None = None,
    value_byte_size: int | None = None,
    value_alignment: int | None = None,
    min_maxs: npt.ArrayLike | None = None,
    min_max_format: int | None = None,
    histogram_entries: npt.ArrayLike | None = None,
    group_histograms: npt.ArrayLike | None = None,
    mesh: Mapping[str, tuple[int, npt.ArrayLike]] | None = None,
    arrays: Mapping[str, npt.ArrayLike] | None = None,
    extra: Iterable[tuple[Uuid, bytes]] = (),
) -> bytes:
    """Builds a deterministic ``.bary`` image from arrays.

    ``values`` holds the payload (typed per ``value_format``, or raw bytes for block
    formats); ``groups`` / ``triangles`` / ``histogram_entries`` / ``group_histograms`` are
    structured arrays of the ``*_DTYPE`` above (or anything numpy converts to them);
    ``min_maxs`` is ``(triangles, 2)``; ``mesh`` maps an Info16 property name (the mesh
    properties, UncompressedMips) to ``(format, data)``; ``arrays`` maps other plain-array
    properties (``MeshGroups``, the mip tables ...) to their data; ``extra`` adds properties
    with unknown ids. The value alignment defaults to 128 for DispC1 and 4 otherwise. The
    result is not validated: call :func:`validate`.
    """
    kind = _FORMAT_DTYPES.get(int(value_format), ("<u1", 1))
    vals = np.ascontiguousarray(np.asarray(values, dtype=kind[0]))
    byte_size = value_byte_size or np.dtype(kind[0]).itemsize * kind[1]
    count = value_count if value_count is not None else vals.nbytes // byte_size
    align = value_alignment or (128 if value_format == Format.DISPC1_R11_UNORM_BLOCK else 4)
    info = ValuesInfo(int(value_format), int(value_layout), int(value_frequency), count, byte_size, align)
    props = [
        Property(STD_IDS["Values"], "Values", info.to_bytes(), _u8(vals), align),
        Property(STD_IDS["Groups"], "Groups", b"", _u8(np.asarray(groups, dtype=GROUP_DTYPE)), 1),
        Property(STD_IDS["Triangles"], "Triangles", b"", _u8(np.asarray(triangles, dtype=TRIANGLE_DTYPE)), 1),
    ]
    if min_maxs is not None:
        fmt = min_max_format
        if fmt is None:
            fmt = {
                Format.DISPC1_R11_UNORM_BLOCK: Format.R11_UNORM_PACK16,
                Format.R11_UNORM_PACKED_ALIGN32: Format.R11_UNORM_PACK16,
                Format.OPAC1_RX_UINT_BLOCK: Format.R8_UINT,
            }.get(Format(value_format), value_format)
        props.append(_info16_property("TriangleMinMaxs", int(fmt), min_maxs))
    if histogram_entries is not None:
        arr = np.asarray(histogram_entries, dtype=HISTOGRAM_ENTRY_DTYPE)
        props.append(Property(STD_IDS["HistogramEntries"], "HistogramEntries", b"", _u8(arr), 1))
    if group_histograms is not None:
        arr = np.asarray(group_histograms, dtype=GROUP_HISTOGRAM_DTYPE)
        props.append(Property(STD_IDS["GroupHistograms"], "GroupHistograms", b"", _u8(arr), 1))
    for name, (fmt, data) in (mesh or {}).items():
        if name not in STD_IDS or _native.std_property_info_size(StdProperty[name]) != 16:
            raise ValueError(f"{name!r} is not a .bary property with an element format")
        props.append(_info16_property(name, int(fmt), data))
    for name, data in (arrays or {}).items():
        if name not in _ARRAY_DTYPES:
            raise ValueError(f"{name!r} is not a plain-array .bary property")
        arr = np.asarray(data, dtype=_ARRAY_DTYPES[name])
        props.append(Property(STD_IDS[name], name, b"", _u8(arr), 1))
    for uuid, payload in extra:
        if tuple(uuid) in _NAME_BY_ID:
            raise ValueError(f"extra property {format_uuid(uuid)} is a standard id; pass it by name")
        props.append(Property(tuple(uuid), None, b"", _u8(payload), 1))  # type: ignore[arg-type]
    return _serialize(props)


def _enum_name(enum_type: type[enum.IntEnum], value: int) -> str:
    try:
        return enum_type(value).name.lower()
    except ValueError:
        return f"unknown({value})"


def _block_format_name(value_format: int, block_format: int) -> str:
    if block_format == 0:
        return "uncompressed"
    table: type[enum.IntEnum] | None = {
        Format.DISPC1_R11_UNORM_BLOCK: BlockFormatDispC1,
        Format.OPAC1_RX_UINT_BLOCK: BlockFormatOpaC1,
    }.get(value_format)  # type: ignore[call-overload]
    return _enum_name(table, block_format) if table else f"unknown({block_format})"


def summary(f: BaryFile) -> dict[str, Any]:
    """What ``microbake bary info --json`` prints: properties, value format, groups, triangle
    count, the (level, block format) histogram counted from the triangles, and min/max."""
    vi = f.values_info
    out: dict[str, Any] = {"bytes": f.size}
    props = []
    for p in f.properties:
        entry: dict[str, Any] = {"name": p.name, "id": format_uuid(p.id), "bytes": int(p.payload.size)}
        e = f.element_info(p.name) if p.name else None
        if e is not None:
            entry["format"] = _format_name(e.format)
            entry["count"] = e.count
        props.append(entry)
    out["properties"] = props
    if vi is not None:
        out["values"] = {
            "format": _format_name(vi.format),
            "format_id": vi.format,
            "layout": _enum_name(ValueLayout, vi.layout),
            "frequency": _enum_name(ValueFrequency, vi.frequency),
            "count": vi.count,
            "byte_size": vi.byte_size,
            "byte_alignment": vi.byte_alignment,
        }
    groups = f.groups
    out["groups"] = [
        {
            "triangle_first": int(g["triangle_first"]),
            "triangle_count": int(g["triangle_count"]),
            "value_first": int(g["value_first"]),
            "value_count": int(g["value_count"]),
            "min_subdiv_level": int(g["min_subdiv_level"]),
            "max_subdiv_level": int(g["max_subdiv_level"]),
            "float_bias": [float(x) for x in g["float_bias"]],
            "float_scale": [float(x) for x in g["float_scale"]],
        }
        for g in (groups if groups is not None else [])
    ]
    tris = f.triangles
    out["triangles"] = 0 if tris is None else int(tris.size)
    hist: dict[tuple[int, int], int] = {}
    if tris is not None and tris.size:
        levels, formats = tris["subdiv_level"].astype(np.int64), tris["block_format"].astype(np.int64)
        keys, counts = np.unique(levels * 65536 + formats, return_counts=True)
        hist = {(int(k) // 65536, int(k) % 65536): int(c) for k, c in zip(keys, counts, strict=True)}
        out["levels"] = {"min": int(levels.min()), "max": int(levels.max())}
    fmt = vi.format if vi else 0
    out["histogram"] = [
        {
            "subdiv_level": lvl,
            "block_format": bf,
            "block_format_name": _block_format_name(fmt, bf),
            "count": c,
        }
        for (lvl, bf), c in sorted(hist.items())
    ]
    mm = f.triangle_min_maxs
    if mm is not None and mm.size:
        out["min_max"] = {
            "source": "TriangleMinMaxs",
            "min": mm[:, 0].min().item(),
            "max": mm[:, 1].max().item(),
        }
    elif vi is not None and fmt not in _BLOCK_FORMATS and f.values is not None and f.values.size:
        vals = f.values
        out["min_max"] = {"source": "Values", "min": vals.min().item(), "max": vals.max().item()}
    out["problems"] = [p.to_dict() for p in f.problems]
    return out


_BLOCK_FORMATS = (Format.DISPC1_R11_UNORM_BLOCK, Format.OPAC1_RX_UINT_BLOCK, Format.R11_UNORM_PACKED_ALIGN32)
