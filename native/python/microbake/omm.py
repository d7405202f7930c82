"""Opacity micromaps: exact, conservative bake from an alpha image over a UV-mapped mesh.

A known state (T or O) holds at every point of its micro-triangle for the sampler named in
the options; anything mixed is unknown (4-state) or promoted (2-state). Normative
description: ``shared/spec/opacity.md``.

>>> result = omm.bake(indices, uvs, alpha, level=6)           # (T, 3), (V, 2), (H, W)
>>> result.descriptors, result.index_buffer(), result.stats()  # API-ready outputs
>>> omm.to_bary([result])                                      # a .bary, one group per bake
"""

from __future__ import annotations

import dataclasses
import enum
import threading
from collections.abc import Callable, Hashable, Sequence
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from microbake import _native, _threads, bary
from microbake.cancel import CancelToken
from microbake.errors import InputError

__all__ = [
    "ADDRESS_MODES",
    "DEFAULTS",
    "DESCRIPTOR_DTYPE",
    "MAX_LEVEL",
    "NOTHING_TO_STORE",
    "OPTIONS",
    "USAGE_DTYPE",
    "VOCABULARY",
    "Bake",
    "OmmError",
    "State",
    "alpha_ranges",
    "auto_levels",
    "bake",
    "block_bytes",
    "decode_block",
    "native_options",
    "parse_address",
    "to_bary",
]

MAX_LEVEL = 12

# VkMicromapTriangleEXT / D3D12 descriptor (8 bytes) and VkMicromapUsageEXT (12 bytes).
DESCRIPTOR_DTYPE = np.dtype([("offset", "<u4"), ("subdivision_level", "<u2"), ("format", "<u2")])
USAGE_DTYPE = np.dtype([("count", "<u4"), ("subdivision_level", "<u4"), ("format", "<u4")])

AddressName = Literal["wrap", "mirror", "clamp", "border", "mirror-once"]

# ---- the option set of one bake -------------------------------------------------------
# The options are omm::BakeOptions' fields (microbake._native.OmmBakeOptions), by name; a
# value is given in the Python vocabulary below (by the field's native type) and set on the
# native struct by name. DEFAULTS are the C++ initialisers, read from a new native struct:
# they are spelled in omm.h only.
_N = _native
VOCABULARY: dict[type, dict[Any, Any]] = {
    _N.OmmCompare: {"gt": _N.OmmCompare.Greater, "ge": _N.OmmCompare.GreaterEqual},
    _N.OmmFilter: {"nearest": _N.OmmFilter.Nearest, "linear": _N.OmmFilter.Linear},
    _N.OmmAddress: {
        "wrap": _N.OmmAddress.Wrap,
        "mirror": _N.OmmAddress.Mirror,
        "clamp": _N.OmmAddress.Clamp,
        "border": _N.OmmAddress.Border,
        "mirror-once": _N.OmmAddress.MirrorOnce,
    },
    _N.OmmFormat: {2: _N.OmmFormat.TwoState, 4: _N.OmmFormat.FourState},
    _N.OmmPromotion: {
        "nearest": _N.OmmPromotion.Nearest,
        "force-opaque": _N.OmmPromotion.ForceOpaque,
        "force-transparent": _N.OmmPromotion.ForceTransparent,
    },
}
# Numbers as NVIDIA's OMM SDK (and its reference vectors) use them.
ADDRESS_MODES = {name: int(mode.value) for name, mode in VOCABULARY[_N.OmmAddress].items()}

_NATIVE_DEFAULTS = _native.OmmBakeOptions()
OPTIONS: tuple[str, ...] = tuple(n for n in vars(_native.OmmBakeOptions) if not n.startswith("_"))


def _python_value(value: Any) -> Any:
    table = VOCABULARY.get(type(value))
    return value if table is None else next(k for k, v in table.items() if v == value)


DEFAULTS: dict[str, Any] = {name: _python_value(getattr(_NATIVE_DEFAULTS, name)) for name in OPTIONS}


def parse_address(address: str | Sequence[str]) -> tuple[str, str]:
    """``"clamp"`` (both), ``"clamp,wrap"`` or ``("clamp", "wrap")`` -> (u mode, v mode)."""
    parts = address.split(",") if isinstance(address, str) else list(address)
    if not 1 <= len(parts) <= 2 or any(p not in ADDRESS_MODES for p in parts):
        raise OmmError(f"address takes one or two of {', '.join(ADDRESS_MODES)} (u,v), not {address!r}")
    return parts[0], parts[-1]


def _native_value(name: str, value: Any) -> Any:
    kind = type(getattr(_NATIVE_DEFAULTS, name))
    table = VOCABULARY.get(kind)
    if table is not None:
        if isinstance(value, kind):
            return value
        if isinstance(value, Hashable) and not isinstance(value, bool) and value in table:
            return table[value]
        raise OmmError(f"{name} must be one of {', '.join(map(str, table))}, not {value!r}")
    if kind is bool:
        if not isinstance(value, (bool, np.bool_)):
            raise OmmError(f"{name} is True or False, not {value!r}")
        return bool(value)
    if kind is int:  # threads: at most the CPUs
        return _threads.clamp(value)
    try:
        return kind(value)
    except (TypeError, ValueError):
        raise OmmError(f"{name} must be a {kind.__name__}, not {value!r}") from None


def native_options(**options: Any) -> _native.OmmBakeOptions:
    """A native option struct: the C++ defaults, with ``options`` (names of :data:`OPTIONS`,
    values in the vocabulary of :data:`VOCABULARY`) set by name. ``address`` (one mode for
    both, ``"u,v"`` or a pair) sets ``address_u`` and ``address_v``; None leaves a default."""
    given = {k: v for k, v in options.items() if v is not None}
    if "address" in given:
        if "address_u" in given or "address_v" in given:
            raise TypeError("give address or address_u / address_v, not both")
        given["address_u"], given["address_v"] = parse_address(given.pop("address"))
    out = _native.OmmBakeOptions()
    for name, value in given.items():
        if name not in DEFAULTS:
            raise TypeError(f"unknown OMM option {name!r}; the options are {', '.join(OPTIONS)} and address")
        setattr(out, name, _native_value(name, value))
    return out


class State(enum.IntEnum):
    TRANSPARENT = 0
    OPAQUE = 1
    UNKNOWN_TRANSPARENT = 2
    UNKNOWN_OPAQUE = 3


class OmmError(InputError):
    """Input the baker cannot take (levels above 12, bad indices, no UVs, a budget too small),
    or an output it cannot make (a ``.bary`` when every triangle is uniform); ``code``: the
    native ``OmmBakeStatus`` when the baker itself refused."""


NOTHING_TO_STORE = "nothing to store: every triangle is uniform (special indices only), a .bary needs at least one OMM"


def block_bytes(block_format: int, level: int) -> int:
    """Bytes of one block of block format 1 (2-state) or 2 (4-state): max(1, 4^level * bits / 8)."""
    return max(1, (1 << (2 * level)) * (1 if block_format == 1 else 2) // 8)


def _images(alpha: npt.ArrayLike | Sequence[npt.ArrayLike]) -> list[npt.NDArray[Any]]:
    """One alpha image (H, W) or a mip chain: uint8 (byte / 255, converted natively) or float32."""
    items = list(alpha) if isinstance(alpha, (list, tuple)) else [alpha]
    out = []
    for a in items:
        arr = np.asarray(a)
        if arr.ndim != 2 or arr.size == 0:
            raise OmmError(f"an alpha image is a non-empty (height, width) array, got shape {arr.shape}")
        out.append(np.ascontiguousarray(arr, dtype=np.uint8 if arr.dtype == np.uint8 else np.float32))
    if not out:
        raise OmmError("at least one alpha image is needed")
    return out


def auto_levels(
    indices: npt.ArrayLike,
    uvs: npt.ArrayLike,
    width: int,
    height: int,
    *,
    texels_per_microtri: float = 2.0,
    max_level: int = 8,
) -> npt.NDArray[np.uint8]:
    """Per-triangle levels from texel density: the lowest L with area / 4^L <= target.

    The UV area is measured in texels of a ``width`` x ``height`` image; degenerate and
    non-finite triangles get level 0.
    """
    if not 0 <= max_level <= MAX_LEVEL:
        raise OmmError(f"max level must be 0..{MAX_LEVEL}, not {max_level}")
    if not texels_per_microtri > 0:
        raise OmmError("texels per micro-triangle must be positive")
    tri = np.asarray(indices, dtype=np.int64).reshape(-1, 3)
    uv = np.asarray(uvs, dtype=np.float64).reshape(-1, 2)
    p = uv[tri] * np.array([width, height], dtype=np.float64)
    area = 0.5 * np.abs(
        (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0])
    )
    area = np.where(np.isfinite(area), area, 0.0)
    with np.errstate(divide="ignore"):
        lv = np.ceil(np.log(np.maximum(area / texels_per_microtri, 1.0)) / np.log(4.0))
    out: npt.NDArray[np.uint8] = np.clip(lv, 0, max_level).astype(np.uint8)
    return out


@dataclasses.dataclass(frozen=True)
class Bake:
    """API-ready outputs of one bake (one primitive).

    ``array``: the blocks back to back; ``descriptors``: one ``DESCRIPTOR_DTYPE`` record per
    OMM (larger blocks first, so each offset is a multiple of its block size); ``indices``:
    per mesh triangle, the OMM index or a special index (-1 T, -2 O, -3 UT, -4 UO);
    ``levels``: the level each triangle was baked at; ``state_counts``: micro-triangles per
    state over all mesh triangles (special indices expanded) as classified, before the
    2-state packing folds unknowns.
    """

    format: int
    array: bytes
    descriptors: npt.NDArray[Any]
    indices: npt.NDArray[np.int32]
    levels: npt.NDArray[np.uint8]
    state_counts: tuple[int, int, int, int]
    nonfinite_triangles: int
    bakes: int

    @property
    def omm_count(self) -> int:
        return len(self.descriptors)

    @property
    def block_format(self) -> int:
        """1 (OC1_2_State) or 2 (OC1_4_State)."""
        return 1 if self.format == 2 else 2

    @property
    def index_format(self) -> int:
        """16 when every index fits a signed 16-bit buffer, else 32."""
        return 16 if self.indices.size == 0 or int(self.indices.max()) < 32768 else 32

    def index_buffer(self) -> bytes:
        dtype = "<i2" if self.index_format == 16 else "<i4"
        return self.indices.astype(dtype).tobytes()

    def descriptor_bytes(self) -> bytes:
        return self.descriptors.tobytes()

    def array_usage(self) -> npt.NDArray[Any]:
        """Blocks per (level, format), for the micromap (array) build."""
        return _usage(self.descriptors["subdivision_level"], self.block_format)

    def index_usage(self) -> npt.NDArray[Any]:
        """Mesh triangles per (level, format) that use an OMM, for the BLAS build."""
        used = self.indices >= 0
        return _usage(self.descriptors["subdivision_level"][self.indices[used]], self.block_format)

    def states(self, triangle: int) -> npt.NDArray[np.uint8]:
        """The 4^level states of one mesh triangle (special indices expanded), bird order."""
        idx = int(self.indices[triangle])
        level = int(self.levels[triangle])
        if idx < 0:
            return np.full(4**level, -idx - 1, dtype=np.uint8)
        d = self.descriptors[idx]
        return decode_block(self.array, int(d["offset"]), int(d["subdivision_level"]), int(d["format"]))

    def stats(self) -> dict[str, Any]:
        total = sum(self.state_counts)
        t, o, ut, uo = self.state_counts
        tri = len(self.indices)
        special = int((self.indices < 0).sum())
        return {
            "format": self.format,
            "triangles": tri,
            "array_bytes": len(self.array),
            "omm_count": self.omm_count,
            "distinct_bakes": self.bakes,
            "special_index_triangles": special,
            "special_index_share": special / tri if tri else 0.0,
            "index_format": self.index_format,
            "micro_triangles": total,
            "fractions": {
                name: (n / total if total else 0.0) for name, n in (("T", t), ("O", o), ("UT", ut), ("UO", uo))
            },
            "known_coverage": (t + o) / total if total else 0.0,
            "nonfinite_uv_triangles": self.nonfinite_triangles,
            "levels": {int(k): int(v) for k, v in zip(*np.unique(self.levels, return_counts=True), strict=True)},
        }


def _usage(levels: npt.NDArray[Any], block_format: int) -> npt.NDArray[Any]:
    lv, counts = np.unique(np.asarray(levels, dtype=np.int64), return_counts=True)
    out = np.zeros(len(lv), dtype=USAGE_DTYPE)
    out["count"], out["subdivision_level"], out["format"] = counts, lv, block_format
    return out


def decode_block(array: bytes | npt.NDArray[np.uint8], offset: int, level: int, fmt: int) -> npt.NDArray[np.uint8]:
    """States of one block (descriptor format 1 or 2) at ``offset`` of the array data."""
    n = 4**level
    a = np.frombuffer(array, np.uint8) if isinstance(array, (bytes, bytearray, memoryview)) else array
    i = np.arange(n)
    out: npt.NDArray[np.uint8]
    if fmt == 1:
        out = ((a[offset + (i >> 3)] >> (i & 7)) & 1).astype(np.uint8)
    else:
        out = ((a[offset + (i >> 2)] >> (2 * (i & 3))) & 3).astype(np.uint8)
    return out


def bake(
    indices: npt.ArrayLike,
    uvs: npt.ArrayLike,
    alpha: npt.ArrayLike | Sequence[npt.ArrayLike],
    *,
    level: int | npt.ArrayLike = 4,
    max_array_bytes: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    cancel: CancelToken | None = None,
    **options: Any,
) -> Bake:
    """Bakes one primitive.

    ``indices``: ``(T, 3)`` vertex ids; ``uvs``: ``(V, 2)`` float texture coordinates with
    v = 0 at the image's first row; ``alpha``: ``(H, W)`` float or uint8 (byte / 255), or a
    list of mips that a known state must hold in; ``level``: one level for all triangles or
    one per triangle (see :func:`auto_levels`). ``max_array_bytes`` lowers the highest
    levels one step at a time until the array data fits (never making a state wrong).
    ``progress(done, total)`` is called from this thread while the bake runs (once the total
    is known) and at its end; an exception it raises stops the native bake and propagates.
    ``cancel``: a :class:`~microbake.cancel.CancelToken` another thread may cancel, which
    makes the call raise :class:`~microbake.errors.Canceled` within one bake task per thread.

    ``options``: omm::BakeOptions by name (:data:`OPTIONS`, defaults :data:`DEFAULTS`, what
    each means in ``microbake.api.models.OmmParams``), e.g. ``format=2``, ``compare="ge"``,
    ``address="clamp,wrap"``. ``compare``: opaque when alpha > cutoff ("gt", NVIDIA's
    default) or >= ("ge", glTF MASK), decided exactly (uint8 alpha in byte units against
    255 * cutoff): a point at the cutoff is transparent under "gt", opaque under "ge", and a
    micro-triangle that touches it and is on the other side elsewhere is unknown.
    """
    idx = np.ascontiguousarray(indices, dtype=np.int64).reshape(-1)
    if idx.size % 3:
        raise OmmError("indices hold 3 vertex ids per triangle")
    uv = np.ascontiguousarray(uvs, dtype=np.float32).reshape(-1)
    if uv.size == 0 and idx.size:
        raise OmmError("the mesh has no texture coordinates")
    if uv.size % 2:
        raise OmmError("uvs hold (u, v) pairs")
    count = idx.size // 3
    if idx.size and (idx.min() < 0 or idx.max() >= uv.size // 2):
        raise OmmError(f"a triangle index is outside the {uv.size // 2} texture coordinates")
    lv = np.asarray(level, dtype=np.int64)
    lv = np.full(count, int(lv)) if lv.ndim == 0 else lv.reshape(-1)
    if lv.size != count:
        raise OmmError(f"levels: {lv.size} given for {count} triangles")
    if lv.size and (lv.min() < 0 or lv.max() > MAX_LEVEL):
        raise OmmError(f"subdivision levels are 0..{MAX_LEVEL}, got {int(lv.max())}")
    opts = native_options(**options)
    images = _images(alpha)
    levels = lv.astype(np.uint8)
    idx32 = idx.astype(np.uint32)
    while True:
        r = _run_native(idx32, uv, levels, images, opts, progress, cancel or CancelToken())
        if max_array_bytes is None or len(r.array) <= max_array_bytes:
            break
        top = int(levels.max())
        if top == 0:
            raise OmmError(
                f"array budget too small: {max_array_bytes} bytes given, {len(r.array)} needed even at level 0"
            )
        levels = np.minimum(levels, top - 1).astype(np.uint8)
    return Bake(
        format=_python_value(opts.format),
        array=r.array,
        descriptors=np.frombuffer(r.descriptors, DESCRIPTOR_DTYPE).copy(),
        indices=r.indices,
        levels=levels,
        state_counts=r.states,
        nonfinite_triangles=r.nonfinite_triangles,
        bakes=r.bakes,
    )


def _call_native(fn: Callable[..., Any], *args: Any) -> Any:
    """A native call; its argument errors and refusals as :class:`OmmError` (with the native
    reason code, if any); :class:`~microbake.errors.Canceled` as it is."""
    try:
        return fn(*args)
    except ValueError as e:  # InputError with the OmmBakeStatus, or an argument check
        raise OmmError(str(e), code=getattr(e, "code", None)) from None


def _run_native(
    idx: Any, uv: Any, levels: Any, images: Any, opts: Any, progress: Any, cancel: CancelToken
) -> _native.OmmBake:
    """The native bake; with ``progress``, on a thread of its own (it releases the GIL) while
    this one reports its counters (nothing until the total is known). If ``progress`` raises,
    the native bake is canceled and joined before the exception goes on."""
    if progress is None:
        result: _native.OmmBake = _call_native(_native.omm_bake, idx, uv, levels, images, opts, None, cancel._flag)
        return result
    counter = np.zeros(2, np.uint64)
    box: dict[str, Any] = {}

    def run() -> None:
        try:
            box["result"] = _call_native(_native.omm_bake, idx, uv, levels, images, opts, counter, cancel._flag)
        except BaseException as e:  # handed to the caller's thread
            box["error"] = e

    worker = threading.Thread(target=run, name="omm-bake", daemon=True)
    worker.start()
    try:
        while worker.is_alive():
            worker.join(0.1)
            done, total = int(counter[0]), int(counter[1])
            if total:  # 0 until the native side has counted the distinct bakes
                progress(done, total)
    except BaseException:
        cancel.cancel()
        worker.join()
        raise
    if "error" in box:
        raise box["error"]
    result = box["result"]
    return result


def alpha_ranges(
    triangles: npt.ArrayLike,
    alpha: npt.ArrayLike | Sequence[npt.ArrayLike],
    **options: Any,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Exact (min, max) of the sampled alpha over each closed UV triangle ``(N, 3, 2)``, for
    the sampler of ``options`` (as :func:`bake`'s: ``filter``, ``address``, ``border_alpha``).

    A uint8 image is evaluated in byte units and divided by 255 at the end (correctly
    rounded), so a bilinear value that is exactly k / 255 - a tie with a cutoff of that
    value, such as a 4-tap sum of 510 against 0.5 - comes back as exactly that number."""
    uv = np.ascontiguousarray(triangles, dtype=np.float64).reshape(-1)
    if uv.size % 6:
        raise OmmError("triangles are (N, 3, 2) texture coordinates")
    lo, hi = _call_native(_native.omm_alpha_ranges, uv, _images(alpha), native_options(**options))
    return lo, hi


def to_bary(bakes: Sequence[Bake]) -> bytes:
    """A ``.bary`` per opacity.md: one Group per bake (primitive), in order.

    Values are the array data (OpaC1_rx_uint_block, per-triangle, bird curve); one bary
    Triangle per OMM; block histograms per group; MeshTriangleMappings holds the index
    buffers (special indices included, R16_sint when every entry fits, else R32_sint) and
    MeshGroups / MeshHistogramEntries / MeshGroupHistograms the per-triangle usage.

    Raises :class:`OmmError` (``NOTHING_TO_STORE``) when no bake has an OMM, i.e. every
    triangle is a special index: a file without triangles is what NVIDIA's validator and
    bary_tool reject, and the index buffers alone are the whole answer then.
    """
    if not bakes:
        raise OmmError("nothing to write: no baked primitive")
    if all(b.omm_count == 0 for b in bakes):
        raise OmmError(NOTHING_TO_STORE)
    values = bytearray()
    groups: list[tuple[Any, ...]] = []
    tris: list[tuple[int, int, int]] = []
    hist: list[tuple[int, int, int]] = []
    mesh_hist: list[tuple[int, int, int]] = []
    ghist: list[tuple[int, int]] = []
    mesh_ghist: list[tuple[int, int]] = []
    mesh_groups: list[tuple[int, int, int, int]] = []
    mappings: list[npt.NDArray[np.int32]] = []
    tri_first = mesh_first = 0
    for b in bakes:
        values += bytes(-len(values) % 4)
        start = len(values)
        values += b.array
        d = b.descriptors
        for rec in d:
            tris.append((int(rec["offset"]), int(rec["subdivision_level"]), int(rec["format"])))
        lv = d["subdivision_level"]
        lo, hi = (int(lv.min()), int(lv.max())) if len(d) else (0, 0)
        groups.append((tri_first, len(d), start, len(b.array), lo, hi, (0.0,) * 4, (1.0,) * 4))
        usage = b.array_usage()
        ghist.append((len(hist), len(usage)))
        hist += [(int(u["count"]), int(u["subdivision_level"]), int(u["format"])) for u in usage]
        iusage = b.index_usage()
        mesh_ghist.append((len(mesh_hist), len(iusage)))
        mesh_hist += [(int(u["count"]), int(u["subdivision_level"]), int(u["format"])) for u in iusage]
        mesh_groups.append((mesh_first, len(b.indices), 0, 0))
        mappings.append(b.indices)
        tri_first += len(d)
        mesh_first += len(b.indices)
    mapping = np.concatenate(mappings) if mappings else np.zeros(0, np.int32)
    small = mapping.size == 0 or (int(mapping.max()) < 32768 and int(mapping.min()) >= -32768)
    mesh = {
        "MeshTriangleMappings": (
            bary.Format.R16_SINT if small else bary.Format.R32_SINT,
            mapping.astype("<i2" if small else "<i4"),
        )
    }
    return bary.build(
        values=np.frombuffer(bytes(values), np.uint8),
        value_format=bary.Format.OPAC1_RX_UINT_BLOCK,
        value_layout=bary.ValueLayout.BIRD_CURVE,
        value_frequency=bary.ValueFrequency.PER_TRIANGLE,
        value_byte_size=1,
        value_alignment=4,
        groups=groups,
        triangles=tris,
        histogram_entries=hist,
        group_histograms=ghist,
        mesh=mesh,
        arrays={
            "MeshGroups": mesh_groups,
            "MeshHistogramEntries": mesh_hist,
            "MeshGroupHistograms": mesh_ghist,
        },
    )
