"""The structural self-check of a written .glb / .gltf (:func:`microbake.gltf.check`): the
container, buffers, views, accessors, index ranges and ``EXT_mesh_opacity_micromap`` per
shared/spec/gltf.md. Its own module beside the reader and writer; ``microbake.gltf``
re-exports :func:`check` and :data:`OMM_EXTENSION`.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from microbake.gltf import _BIN_CHUNK, _COMPONENTS, _GLB_MAGIC, _JSON_CHUNK, COMPONENT_DTYPES, Document, GltfError, _int

__all__ = ["OMM_EXTENSION", "check"]

OMM_EXTENSION = "EXT_mesh_opacity_micromap"
_INDEX_TYPES = {5121, 5123, 5125}  # index accessors: UNSIGNED_BYTE / SHORT / INT
_MICROMAP_INDEX_TYPES = {5120: 8, 5121: 8, 5122: 16, 5123: 16, 5124: 32, 5125: 32}  # type -> bits
_MODES = range(7)  # POINTS .. TRIANGLE_FAN
_TRIANGLES = 4


class _Checker:
    """One run of :func:`check`: the problems found so far and the document's parts."""

    def __init__(self, js: dict[str, Any], buffers: list[bytes | memoryview | None]) -> None:
        self.js = js
        self.buffers = buffers
        self.problems: list[dict[str, str]] = []
        self.micromaps: list[int | None] = []  # records per micromap (None: unreadable)
        self.bad_views: set[int] = set()  # views whose own fields are broken
        self.omm_primitives = 0  # primitives with the extension
        self._items: dict[str, list[Any]] = {}

    def problem(self, code: str, pointer: str, message: str) -> None:
        self.problems.append({"code": code, "severity": "error", "pointer": pointer, "message": message})

    def items(self, key: str) -> list[Any]:
        """The root array ``key`` (empty when it is not an array of objects: see :meth:`roots`)."""
        if key not in self._items:
            v = self.js.get(key, [])
            self._items[key] = v if isinstance(v, list) and all(isinstance(x, dict) for x in v) else []
        return self._items[key]

    def roots(self) -> None:
        for key in ("buffers", "bufferViews", "accessors", "images", "samplers", "textures", "materials", "meshes"):
            v = self.js.get(key, [])
            if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
                self.problem("ROOT_ARRAY", f"/{key}", "must be an array of objects")

    def ref(self, obj: Any, key: str, target: str, pointer: str, *, required: bool = False) -> int | None:
        """obj[key] when it is a valid index into the root array ``target``, else None (and a problem)."""
        if not isinstance(obj, dict) or key not in obj:
            if required:
                self.problem("MISSING_PROPERTY", pointer, f"{key} is required")
            return None
        v, n = obj[key], len(self.items(target))
        if not _int(v) or not 0 <= v < n:
            self.problem("UNRESOLVED_REFERENCE", f"{pointer}/{key}", f"{v!r} names no {target[:-1]} (there are {n})")
            return None
        return int(v)

    # -- the binary layout: buffers, views, accessors --------------------------------------
    def buffers_and_views(self) -> None:
        for i, b in enumerate(self.items("buffers")):
            n = b.get("byteLength") if isinstance(b, dict) else None
            if not _int(n) or n < 1:
                self.problem("BUFFER_BYTE_LENGTH", f"/buffers/{i}", f"byteLength must be an integer >= 1, not {n!r}")
                continue
            data = self.buffers[i] if i < len(self.buffers) else None
            if data is not None and len(data) < int(n):
                self.problem("BUFFER_DATA_SHORT", f"/buffers/{i}", f"{len(data)} bytes of data for byteLength {n}")
        for i, v in enumerate(self.items("bufferViews")):
            where = f"/bufferViews/{i}"
            b = self.ref(v, "buffer", "buffers", where, required=True)
            off, n, stride = v.get("byteOffset", 0), v.get("byteLength"), v.get("byteStride")
            if not _int(off) or off < 0 or not _int(n) or n < 1:
                self.problem("BUFFER_VIEW_RANGE", where, f"byteOffset {off!r} / byteLength {n!r} are not a valid range")
                self.bad_views.add(i)
                continue
            if stride is not None and (not _int(stride) or not 4 <= stride <= 252 or stride % 4):
                self.problem("BUFFER_VIEW_STRIDE", where, f"byteStride {stride!r} is not a multiple of 4 in 4..252")
                self.bad_views.add(i)
            if b is not None and _int(size := self.items("buffers")[b].get("byteLength")) and off + n > size:
                self.problem("BUFFER_VIEW_TOO_LONG", where, f"bytes {off}..{off + n} lie past buffer {b}'s {size}")

    def accessors(self) -> None:
        views = self.items("bufferViews")
        for i, a in enumerate(self.items("accessors")):
            where = f"/accessors/{i}"
            ct, type_, count = a.get("componentType"), a.get("type"), a.get("count")
            if ct not in COMPONENT_DTYPES or type_ not in _COMPONENTS or not _int(count) or count < 1:
                self.problem(
                    "ACCESSOR_FORMAT", where, f"componentType {ct!r}, type {type_!r}, count {count!r} is not valid"
                )
                continue
            size = np.dtype(COMPONENT_DTYPES[ct]).itemsize
            if a.get("normalized") and ct in (5125, 5126):
                self.problem("ACCESSOR_NORMALIZED", where, "only 8- and 16-bit integers can be normalized")
            for key in ("min", "max"):
                if key in a and (not isinstance(a[key], list) or len(a[key]) != _COMPONENTS[type_]):
                    self.problem("ACCESSOR_MIN_MAX", f"{where}/{key}", f"{key} needs {_COMPONENTS[type_]} numbers")
            v = self.ref(a, "bufferView", "bufferViews", where)
            if v is None or v in self.bad_views:
                continue
            view = views[v]
            off = a.get("byteOffset", 0)
            if not _int(off) or off < 0 or off % size or view.get("byteOffset", 0) % size:
                self.problem("ACCESSOR_ALIGNMENT", where, f"byteOffset {off!r} is not aligned to its {size}-byte type")
                continue
            elem = size * _COMPONENTS[type_]
            stride = view.get("byteStride") or elem
            if stride < elem:
                self.problem("ACCESSOR_STRIDE", where, f"bufferView {v} byteStride {stride} < element size {elem}")
            elif _int(view.get("byteLength")) and off + stride * (count - 1) + elem > view["byteLength"]:
                self.problem(
                    "ACCESSOR_TOO_LONG",
                    where,
                    f"{count} elements from byte {off} run past bufferView {v}'s {view['byteLength']} bytes",
                )

    def read(self, index: int) -> npt.NDArray[Any] | None:
        """Accessor ``index`` as integers or floats (SCALAR: flat), None when it cannot be read
        (a problem was already reported for it, or its buffer was not given)."""
        where = f"/accessors/{index}"
        if any(p["pointer"] == where or p["pointer"].startswith(where + "/") for p in self.problems):
            return None
        a = self.items("accessors")[index]
        if "bufferView" not in a or "sparse" in a:
            return None  # all zeros / sparse: not written by Microbake
        view = self.items("bufferViews")[a["bufferView"]]
        data = self.view_bytes(a["bufferView"])
        if data is None:
            return None
        dtype = np.dtype(COMPONENT_DTYPES[a["componentType"]])
        n = _COMPONENTS[a["type"]]
        stride = view.get("byteStride") or dtype.itemsize * n
        rows = np.frombuffer(data, np.uint8, stride * (a["count"] - 1) + dtype.itemsize * n, a.get("byteOffset", 0))
        out = np.lib.stride_tricks.as_strided(rows, (a["count"], dtype.itemsize * n), (stride, 1)).copy()
        return out.view(dtype).reshape(-1)

    # -- meshes ------------------------------------------------------------------------------
    def meshes(self) -> None:
        accs = self.items("accessors")
        for mi, mesh in enumerate(self.items("meshes")):
            prims = mesh.get("primitives") if isinstance(mesh, dict) else None
            if not isinstance(prims, list) or not prims:
                self.problem("MESH_PRIMITIVES", f"/meshes/{mi}", "primitives must be a non-empty array")
                continue
            for pi, prim in enumerate(prims):
                where = f"/meshes/{mi}/primitives/{pi}"
                attrs = prim.get("attributes") if isinstance(prim, dict) else None
                if not isinstance(attrs, dict) or not attrs:
                    self.problem("MESH_PRIMITIVE_ATTRIBUTES", where, "attributes must be a non-empty object")
                    continue
                mode = prim.get("mode", _TRIANGLES)
                if mode not in _MODES:
                    self.problem("MESH_PRIMITIVE_MODE", where, f"mode {mode!r} is not 0..6")
                counts = {}
                for name in attrs:
                    if (k := self.ref(attrs, name, "accessors", where)) is not None and _int(accs[k].get("count")):
                        counts[name] = accs[k]["count"]
                if len(set(counts.values())) > 1:
                    self.problem("MESH_PRIMITIVE_COUNTS", f"{where}/attributes", f"attribute counts differ: {counts}")
                vertices = counts.get("POSITION", max(counts.values(), default=0))
                self.ref(prim, "material", "materials", where)
                k = self.ref(prim, "indices", "accessors", where)
                if k is None:
                    n = vertices
                else:
                    n = accs[k].get("count", 0)
                    self.index_accessor(k, f"{where}/indices", vertices)
                if mode == _TRIANGLES and _int(n) and n % 3:
                    self.problem("MESH_PRIMITIVE_TRIANGLES", where, f"{n} vertices is not a whole number of triangles")
                ext = (
                    prim.get("extensions", {}).get(OMM_EXTENSION) if isinstance(prim.get("extensions"), dict) else None
                )
                if ext is not None:
                    self.omm_primitive(ext, f"{where}/extensions/{OMM_EXTENSION}", mode, n // 3 if _int(n) else 0)

    def index_accessor(self, k: int, where: str, vertices: int) -> None:
        a = self.items("accessors")[k]
        if a.get("componentType") not in _INDEX_TYPES or a.get("type") != "SCALAR" or a.get("normalized"):
            self.problem("MESH_PRIMITIVE_INDICES", where, "indices must be a SCALAR UNSIGNED_BYTE/SHORT/INT accessor")
            return
        v = a.get("bufferView")
        if _int(v) and 0 <= v < len(self.items("bufferViews")) and "byteStride" in self.items("bufferViews")[v]:
            self.problem("MESH_PRIMITIVE_INDICES", where, f"bufferView {v} of indices has a byteStride")
        values = self.read(k)
        if values is not None and values.size and int(values.max()) >= vertices:
            self.problem("ACCESSOR_INDEX_OOB", where, f"index {int(values.max())} >= the {vertices} vertices")

    # -- EXT_mesh_opacity_micromap (shared/spec/gltf.md) ---------------------------------------
    def omm_root(self) -> list[int | None]:
        """Records per micromap (None where it cannot be read); problems of the root extension."""
        used, required = self.js.get("extensionsUsed", []), self.js.get("extensionsRequired", [])
        for r in required if isinstance(required, list) else []:
            if r not in (used if isinstance(used, list) else []):
                self.problem("EXTENSION_NOT_USED", "/extensionsRequired", f"{r} is required but not in extensionsUsed")
        root = self.js.get("extensions", {}).get(OMM_EXTENSION) if isinstance(self.js.get("extensions"), dict) else None
        if root is None:
            return []
        where = f"/extensions/{OMM_EXTENSION}"
        if OMM_EXTENSION not in (used if isinstance(used, list) else []):
            self.problem("EXTENSION_NOT_DECLARED", "/extensionsUsed", f"{OMM_EXTENSION} is used but not listed")
        if isinstance(required, list) and OMM_EXTENSION in required:
            self.problem("EXTENSION_REQUIRED", "/extensionsRequired", f"{OMM_EXTENSION} must not be required")
        maps = root.get("micromaps") if isinstance(root, dict) else None
        if not isinstance(maps, list) or not all(isinstance(m, dict) for m in maps):
            self.problem("MICROMAPS", where, "micromaps must be an array of objects")
            return []
        return [self.micromap(m, f"{where}/micromaps/{i}") for i, m in enumerate(maps)]

    def view_bytes(self, index: int) -> bytes | memoryview | None:
        if index in self.bad_views:
            return None
        view = self.items("bufferViews")[index]
        b = view.get("buffer")
        data = self.buffers[b] if _int(b) and 0 <= b < len(self.buffers) else None
        if isinstance(data, bytes):
            data = memoryview(data)
        off, n = view.get("byteOffset", 0), view.get("byteLength")
        if data is None or not _int(off) or not _int(n) or off < 0 or off + n > len(data):
            return None
        return data[int(off) : int(off) + int(n)]

    def micromap(self, m: dict[str, Any], where: str) -> int | None:
        views = self.items("bufferViews")
        dv, tv = (
            self.ref(m, "data", "bufferViews", where, required=True),
            self.ref(m, "triangles", "bufferViews", where, required=True),
        )
        for v in (dv, tv):
            if v is not None and "byteStride" in views[v]:
                self.problem("MICROMAP_STRIDE", where, f"bufferView {v} must not define byteStride")
        usage: list[Any] = [m.get(k) for k in ("usageCounts", "usageLevels", "usageFormats")]
        if not all(isinstance(u, list) and all(_int(x) for x in u) for u in usage) or len({len(u) for u in usage}) != 1:
            self.problem(
                "MICROMAP_USAGE", where, "usageCounts, usageLevels and usageFormats: equal-length integer arrays"
            )
            usage = [[], [], []]
        if any(c < 1 for c in usage[0]):
            self.problem("MICROMAP_USAGE", f"{where}/usageCounts", "every count must be >= 1")
        if dv is None or tv is None:
            return None
        data, tri = self.view_bytes(dv), self.view_bytes(tv)
        if data is None or tri is None:
            return None
        if len(tri) % 8:
            self.problem(
                "MICROMAP_TRIANGLES", where, f"triangles bufferView {tv}: {len(tri)} bytes, not 8-byte records"
            )
            return None
        rec = np.frombuffer(tri, np.dtype([("offset", "<u4"), ("level", "<u2"), ("format", "<u2")]))
        level, fmt, off = rec["level"].astype(np.int64), rec["format"].astype(np.int64), rec["offset"].astype(np.int64)
        bad = (level > 12) | ((fmt != 1) & (fmt != 2))
        if bad.any():
            t = int(np.argmax(bad))
            self.problem(
                "MICROMAP_RECORD", where, f"record {t}: level {level[t]}, format {fmt[t]} (levels 0..12, formats 1, 2)"
            )
            return None
        size = np.maximum(1, (np.int64(1) << (2 * level)) * fmt // 8)  # bits: 4^level * (1 or 2)
        end = off + size
        if len(rec) and int(end.max()) > len(data):
            t = int(np.argmax(end > len(data)))
            self.problem("MICROMAP_RECORD", where, f"record {t}: bytes {off[t]}..{end[t]} lie past data's {len(data)}")
        order = np.argsort(off, kind="stable")
        if len(rec) > 1 and bool((end[order][:-1] > off[order][1:]).any()):
            self.problem("MICROMAP_OVERLAP", where, "two records' regions overlap in data")
        have = dict(zip(*np.unique(level * 4 + fmt, return_counts=True), strict=True))
        want: dict[int, int] = {}
        for c, lv, f in zip(*usage, strict=True):
            want[lv * 4 + f] = want.get(lv * 4 + f, 0) + c
        if {int(k): int(v) for k, v in have.items()} != want:
            self.problem("MICROMAP_USAGE", where, "the usage counts do not add up to the records per (level, format)")
        return len(rec)

    def omm_primitive(self, ext: Any, where: str, mode: Any, triangles: int) -> None:
        self.omm_primitives += 1
        if not isinstance(ext, dict):
            self.problem("MICROMAP_PRIMITIVE", where, "must be an object")
            return
        if mode != _TRIANGLES:
            self.problem("MICROMAP_PRIMITIVE", where, "the primitive's mode must be TRIANGLES")
        maps = self.micromaps
        m = ext.get("micromap")
        if not _int(m) or not 0 <= m < len(maps):
            self.problem(
                "UNRESOLVED_REFERENCE", f"{where}/micromap", f"{m!r} names no micromap (there are {len(maps)})"
            )
            return
        records, base = maps[m], ext.get("micromapBaseTriangle", 0)
        if not _int(base) or base < 0:
            self.problem("MICROMAP_PRIMITIVE", where, f"micromapBaseTriangle {base!r} must be an integer >= 0")
            return
        if "micromapIndices" not in ext:
            lookup: npt.NDArray[Any] | None = np.arange(triangles, dtype=np.int64)
        else:
            k = self.ref(ext, "micromapIndices", "accessors", where)
            if k is None:
                return
            a = self.items("accessors")[k]
            bits = _MICROMAP_INDEX_TYPES.get(a.get("componentType", 0))
            if bits is None or a.get("type") != "SCALAR" or a.get("normalized"):
                self.problem(
                    "MICROMAP_INDICES", where, "micromapIndices must be a SCALAR, not normalized integer accessor"
                )
                return
            if a.get("count") != triangles:
                self.problem(
                    "MICROMAP_INDICES", where, f"micromapIndices count {a.get('count')} != {triangles} triangles"
                )
            v = a.get("bufferView")
            if _int(v) and 0 <= v < len(self.items("bufferViews")) and "byteStride" in self.items("bufferViews")[v]:
                self.problem("MICROMAP_INDICES", where, f"micromapIndices' bufferView {v} must not define byteStride")
            lookup = self.read(k)
            if lookup is not None:
                lookup = lookup.astype(np.int64)
                if a["componentType"] in (5121, 5123, 5125):  # two's complement in unsigned types
                    lookup = np.where(lookup >= 1 << (bits - 1), lookup - (1 << bits), lookup)
        if lookup is None or records is None or not lookup.size:
            return
        if int(lookup.min()) < -4:
            self.problem("MICROMAP_INDICES", where, f"index {int(lookup.min())} is below the special indices -1..-4")
        top = int(lookup.max())
        if top >= 0 and top + base >= records:
            self.problem("MICROMAP_INDICES", where, f"index {top} + base {base} names no record (there are {records})")


def _glb_chunks(data: bytes, problem: Any) -> tuple[bytes, memoryview | None] | None:
    """(JSON chunk, BIN chunk or None) of a GLB; None (and problems) when the container is broken."""
    if len(data) < 20:
        problem("GLB_HEADER", "", f"{len(data)} bytes: shorter than a GLB header and its first chunk")
        return None
    magic, version, length = struct.unpack_from("<III", data)
    if magic != _GLB_MAGIC or version != 2 or length != len(data) or length % 4:
        problem("GLB_HEADER", "", f"magic {magic:#x}, version {version}, length {length} for {len(data)} bytes")
        return None
    jlen, jtype = struct.unpack_from("<II", data, 12)
    if jtype != _JSON_CHUNK or jlen % 4 or 20 + jlen > length:
        problem("GLB_CHUNK", "", f"the first chunk must be JSON, 4-byte aligned, inside the file ({jtype:#x}, {jlen})")
        return None
    view = memoryview(data)  # slices without copies
    js, pos, bin_ = bytes(view[20 : 20 + jlen]), 20 + jlen, None
    if pos < length:
        if pos + 8 > length:
            problem("GLB_CHUNK", "", "bytes after the JSON chunk that are not a chunk")
            return None
        blen, btype = struct.unpack_from("<II", data, pos)
        if btype != _BIN_CHUNK or blen % 4 or pos + 8 + blen != length:
            problem(
                "GLB_CHUNK", "", f"the second chunk must be BIN, 4-byte aligned, ending the file ({btype:#x}, {blen})"
            )
            return None
        bin_ = view[pos + 8 : pos + 8 + blen]
    return js, bin_


def check(data: bytes, *, base: Path | None = None) -> dict[str, Any]:
    """A structural self-check of a .glb (or .gltf JSON, its external buffers read from
    ``base``) as Microbake writes it; the report is a dict:

    ``valid`` (no problem), ``problems`` (each ``code``, ``severity`` "error", a JSON
    ``pointer`` and a ``message``), ``extension`` (:data:`OMM_EXTENSION` when the file
    has it, else None), ``micromaps`` and ``primitives`` (how many carry it).

    Checked: the GLB container (header, chunk types, lengths, alignment); buffers hold their
    byteLength (the BIN chunk at most 3 bytes more); views lie inside their buffers, strides
    4..252 by 4; accessors have valid component types, types and counts, are aligned and lie
    inside their views; primitives' attribute counts agree, indices are unsigned SCALARs
    below the vertex count, TRIANGLES are whole; every reference resolves; and
    ``EXT_mesh_opacity_micromap`` as in ``shared/spec/gltf.md``: listed in extensionsUsed
    and not required, micromaps' views without byteStride, 8-byte records of levels 0..12
    and formats 1 or 2 whose regions lie inside ``data`` and do not overlap, usage counts
    >= 1 that add up to the records per (level, format), and per primitive a micromap that
    exists, TRIANGLES, micromapIndices a SCALAR non-normalized integer accessor of one
    entry per triangle whose values are special indices -1..-4 or name existing records.
    It does not decode images or check animation, skins or other extensions: glTF-Validator
    does that in the tests.
    """
    problems: list[dict[str, str]] = []

    def problem(code: str, pointer: str, message: str) -> None:
        problems.append({"code": code, "severity": "error", "pointer": pointer, "message": message})

    def report(c: _Checker | None) -> dict[str, Any]:
        ext = None
        counts = {"micromaps": 0, "primitives": 0}
        if c is not None:
            root = c.js.get("extensions", {}) if isinstance(c.js.get("extensions"), dict) else {}
            if OMM_EXTENSION in root:
                ext = OMM_EXTENSION
                counts["micromaps"] = len(c.micromaps)
                counts["primitives"] = c.omm_primitives
        return {"valid": not problems, "problems": problems, "extension": ext, **counts}

    glb = data[:4] == b"glTF"
    if glb:
        chunks = _glb_chunks(data, problem)
        if chunks is None:
            return report(None)
        js_bytes, bin_ = chunks
    else:
        js_bytes, bin_ = data, None
    try:
        js = json.loads(js_bytes.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        problem("JSON", "", f"not JSON ({e})")
        return report(None)
    asset = js.get("asset") if isinstance(js, dict) else None
    if not isinstance(asset, dict) or asset.get("version") != "2.0":
        problem("ASSET", "/asset", 'asset.version must be "2.0"')
        return report(None)
    buffers: list[bytes | memoryview | None] = []
    for i, b in enumerate(_Checker(js, []).items("buffers")):
        uri = b.get("uri") if isinstance(b, dict) else None
        if uri is None:
            if not (glb and i == 0 and bin_ is not None):
                problem("BUFFER_MISSING_DATA", f"/buffers/{i}", "no uri and not the GLB's BIN chunk")
                buffers.append(None)
                continue
            if _int(n := b.get("byteLength")) and len(bin_) > n + 3:
                problem("GLB_BIN_LENGTH", f"/buffers/{i}", f"BIN chunk of {len(bin_)} bytes for byteLength {n}")
            buffers.append(bin_)
            continue
        try:
            buffers.append(Document(js, [], base, "glTF")._resolve(uri) if isinstance(uri, str) else None)
        except GltfError as e:
            problem("BUFFER_URI", f"/buffers/{i}", str(e))
            buffers.append(None)
    c = _Checker(js, buffers)
    c.problems = problems
    c.roots()
    c.buffers_and_views()
    c.accessors()
    c.micromaps = c.omm_root()
    for key, refs in (
        ("images", [("bufferView", "bufferViews")]),
        ("textures", [("source", "images"), ("sampler", "samplers")]),
    ):
        for i, item in enumerate(c.items(key)):
            for field, target in refs:
                c.ref(item, field, target, f"/{key}/{i}")
    c.meshes()
    return report(c)
