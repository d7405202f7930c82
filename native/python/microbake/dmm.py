"""Displacement ``.bary`` files: compress uncompressed displacement to DispC1 and back.

``compress_bary`` reads an uncompressed displacement ``.bary`` (R11_unorm_pack16, R16_unorm,
R8_unorm, or R32_sfloat with group bias/scale), compresses every triangle watertight with
:func:`microbake.dispc1.compress_mesh`, and writes a complete DispC1 ``.bary``: values (128-byte
aligned), groups, triangles, histograms, TriangleMinMaxs of the decoded values, the mesh
properties of the input and, with ``mips=True``, packed uncompressed mips. ``decompress_bary``
turns a DispC1 file back into R11_unorm_pack16.

Packed mips (optional in bary.md) are what a rasteriser reads instead of decoding blocks at low
detail: every triangle of level >= ``MIP_MIN_LEVEL`` gets its decoded values at the
``MIP_LEVEL`` vertices (the 15 corners of its level-2 sub-triangles), bird order, packed as
R11_unorm_packed_align32 (11 bits LSB-first in little-endian u32 words, 24 bytes per
triangle). TriangleUncompressedMips holds each triangle's byte offset from its group's
``mipFirst`` and the mip level (``~0`` and 0 for a triangle without one); GroupUncompressedMips
each group's byte range. The levels are those NVIDIA's micromesh rasteriser reads.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from microbake import bary, dispc1, grid, obj
from microbake.cancel import CancelToken
from microbake.errors import InputError

__all__ = [
    "MIP_LEVEL",
    "MIP_MIN_LEVEL",
    "DmmError",
    "compress_bary",
    "decompress_bary",
    "mip_values",
    "pack_r11",
    "read_mesh_triangles",
    "read_obj_triangles",
    "unpack_r11",
]

MIP_LEVEL = 2  # the level of a packed mip
MIP_MIN_LEVEL = 4  # triangles from this level up get one
NO_MIP = 0xFFFFFFFF

F = bary.Format
_UNORM_MAX: dict[int, int] = {F.R11_UNORM_PACK16: 2047, F.R16_UNORM: 65535, F.R8_UNORM: 255}
_CARRIED = (  # mesh properties copied as they are
    "MeshGroups",
    "MeshDisplacementDirections",
    "MeshDisplacementDirectionBounds",
    "MeshTriangleMappings",
    "MeshTriangleFlags",
    "MeshPositions",
    "MeshTriangleIndices",
)


class DmmError(InputError):
    """The input cannot be compressed or decompressed; the message says why."""


@dataclasses.dataclass(frozen=True)
class _Triangles:
    levels: npt.NDArray[np.int64]
    values: npt.NDArray[np.uint16]  # UNORM11, per triangle back to back
    groups: list[tuple[int, int]]  # (first triangle, count)
    bias: list[tuple[float, float, float, float]]
    scale: list[tuple[float, float, float, float]]


def read_obj_triangles(path: str) -> npt.NDArray[np.uint32]:
    """The triangles of an OBJ file's ``f`` lines as ``(T, 3)`` 0-based vertex ids (faces
    with more corners are fanned), from :func:`microbake.obj.read_obj`."""
    try:
        return obj.read_obj(path).positions
    except obj.ObjError as e:
        raise DmmError(str(e)) from None


def read_mesh_triangles(path: str) -> npt.NDArray[np.uint32]:
    """``(T, 3)`` topology ids of a mesh file's triangles: OBJ (its position ids), or glTF /
    GLB (the TRIANGLES primitives of every mesh, in order, vertices welded by equal POSITION
    so that seams duplicated for UVs or normals still count as shared edges)."""
    suffix = path.lower().rsplit(".", 1)[-1]
    if suffix == "obj":
        return read_obj_triangles(path)
    if suffix not in ("gltf", "glb"):
        raise DmmError(f"{path}: a mesh is an .obj, .gltf or .glb")
    from microbake import gltf

    try:
        doc = gltf.load(path)
    except gltf.GltfError as e:
        raise DmmError(str(e)) from None
    positions, tris = [], []
    base = 0
    for m in doc.json.get("meshes", []):
        for prim in m.get("primitives", []):
            if prim.get("mode", 4) != 4 or "POSITION" not in prim.get("attributes", {}):
                continue
            pos = np.asarray(doc.accessor(prim["attributes"]["POSITION"], "VEC3"), np.float32).reshape(-1, 3)
            if "indices" in prim:
                idx = np.asarray(doc.accessor(prim["indices"], "SCALAR"), np.int64).reshape(-1)
                if idx.size and (idx.min() < 0 or idx.max() >= len(pos)):
                    raise DmmError(f"{path}: an index of accessor {prim['indices']} is past the {len(pos)} vertices")
            else:
                idx = np.arange(len(pos), dtype=np.int64)
            tris.append(idx[: len(idx) // 3 * 3].reshape(-1, 3) + base)
            positions.append(pos)
            base += len(pos)
    if not tris:
        raise DmmError(f"{path}: no TRIANGLES primitive with POSITION")
    allpos = np.concatenate(positions)
    _, weld = np.unique(allpos.view(np.dtype((np.void, 12))).reshape(-1), return_inverse=True)
    return weld.reshape(-1).astype(np.uint32)[np.concatenate(tris)]


def _topology(f: bary.BaryFile, triangle_count: int, mesh: npt.NDArray[np.uint32] | None) -> npt.NDArray[np.uint32]:
    """Vertex ids (W, U, V) per bary triangle, from --mesh or MeshTriangleIndices."""
    if mesh is None:
        arr = f.array("MeshTriangleIndices")
        if arr is None:
            raise DmmError(
                "the input has no MeshTriangleIndices, so its triangles' neighbours are unknown: pass --mesh FILE"
            )
        mesh = np.asarray(arr, dtype=np.uint32)
    tri = np.asarray(mesh, dtype=np.uint32).reshape(-1, 3)
    mapping = f.array("MeshTriangleMappings")
    if mapping is not None:
        m = np.asarray(mapping, dtype=np.int64).reshape(-1)
        if len(m) != len(tri):
            raise DmmError(f"MeshTriangleMappings has {len(m)} entries for {len(tri)} mesh triangles")
        out = np.full((triangle_count, 3), 0xFFFFFFFF, dtype=np.uint32)
        ok = (m >= 0) & (m < triangle_count)
        out[m[ok]] = tri[ok]
        missing = np.flatnonzero((out == 0xFFFFFFFF).all(axis=1))
        # bary triangles no mesh triangle maps to get vertices of their own
        out[missing] = (np.arange(3 * len(missing), dtype=np.uint32) + np.uint32(2**31)).reshape(-1, 3)
        return out
    if len(tri) != triangle_count:
        raise DmmError(f"the mesh has {len(tri)} triangles, the .bary {triangle_count}")
    return tri


def _read_uncompressed(f: bary.BaryFile) -> tuple[_Triangles, str]:
    vi, groups, tris, values = f.values_info, f.groups, f.triangles, f.values
    if vi is None or groups is None or tris is None or values is None:
        raise DmmError("the input has no Values, Groups or Triangles")
    if vi.format == F.DISPC1_R11_UNORM_BLOCK:
        raise DmmError("the input is already DispC1-compressed (use `microbake dmm decompress`)")
    if vi.format not in (*_UNORM_MAX, F.R32_SFLOAT) or vi.frequency != bary.ValueFrequency.PER_VERTEX:
        raise DmmError(
            f"values are format {vi.format}, frequency {vi.frequency}: expected per-vertex "
            "R11_UNORM_PACK16, R16_UNORM, R8_UNORM or R32_SFLOAT displacement"
        )
    layout = "umajor" if vi.layout == bary.ValueLayout.UMAJOR else "bird"
    has_bounds = f.has("MeshDisplacementDirectionBounds")
    levels = tris["subdiv_level"].astype(np.int64)
    if levels.size and levels.max() > 5:
        raise DmmError(f"DispC1 takes levels 0..5; triangle {int(np.argmax(levels))} has level {int(levels.max())}")
    if np.any(tris["block_format"] != 0):
        raise DmmError("the input triangles are not uncompressed (blockFormat != 0)")
    out_values, out_groups, bias, scale = [], [], [], []
    for g in groups:
        tf, tc, vf = int(g["triangle_first"]), int(g["triangle_count"]), int(g["value_first"])
        gb, gs = [float(x) for x in g["float_bias"]], [float(x) for x in g["float_scale"]]
        chunks = []
        for t in range(tf, tf + tc):
            n = grid.vertex_count(int(levels[t]))
            start = vf + int(tris["values_offset"][t])
            chunks.append(np.asarray(values[start : start + n]).reshape(-1))
        raw = np.concatenate(chunks) if chunks else np.zeros(0)
        if vi.format in _UNORM_MAX:
            q = raw.astype(np.float64) * (2047.0 / _UNORM_MAX[vi.format])
            out_values.append(
                np.rint(q).astype(np.uint16) if vi.format != F.R11_UNORM_PACK16 else raw.astype(np.uint16)
            )
            bias.append(tuple(gb))
            scale.append(tuple(gs))
        else:
            real = raw.astype(np.float64) * gs[0] + gb[0]
            if not np.all(np.isfinite(real)):
                raise DmmError("the float displacement values hold NaN or Inf")
            if has_bounds:  # group bias/scale must stay 0/1: the values are the unorm
                lo, span = 0.0, 1.0
                if real.size and (real.min() < 0 or real.max() > 1):
                    raise DmmError("with direction bounds, float displacement must lie in [0, 1]")
            else:
                lo = float(real.min()) if real.size else 0.0
                span = float(real.max()) - lo if real.size else 1.0
                span = span if span > 0 else 1.0
            out_values.append(np.rint((real - lo) / span * 2047.0).clip(0, 2047).astype(np.uint16))
            bias.append((lo, *gb[1:]))
            scale.append((span, *gs[1:]))
        out_groups.append((tf, tc))
    vals = np.concatenate(out_values) if out_values else np.zeros(0, np.uint16)
    return _Triangles(levels, vals, out_groups, bias, scale), layout  # type: ignore[arg-type]


def _histogram(levels: Sequence[int], formats: Sequence[int]) -> list[tuple[int, int, int]]:
    counts: dict[tuple[int, int], int] = {}
    for lv, bf in zip(levels, formats, strict=True):
        counts[(int(lv), int(bf))] = counts.get((int(lv), int(bf)), 0) + 1
    return [(c, lv, bf) for (lv, bf), c in sorted(counts.items())]


def _carried(f: bary.BaryFile) -> dict[str, tuple[int, Any]]:
    mesh: dict[str, tuple[int, Any]] = {}
    for name in _CARRIED:
        e = f.element_info(name)
        if e is not None:
            mesh[name] = (e.format, f.array(name))
    return mesh


def _pack_rows(rows: npt.NDArray[Any]) -> npt.NDArray[np.uint32]:
    """Each row of UNORM11 values as R11_unorm_packed_align32 words: ``(M, k)`` -> ``(M, ceil(11k/32))``."""
    m, k = rows.shape
    n = (k * 11 + 31) // 32
    words = np.zeros((m, n + 1), dtype=np.uint64)
    for i in range(k):
        words[:, (i * 11) >> 5] |= (rows[:, i].astype(np.uint64) & 0x7FF) << np.uint64((i * 11) & 31)
    low = words & 0xFFFFFFFF
    low[:, 1:] |= words[:, :-1] >> np.uint64(32)  # the bits that spilled into the next word
    return low[:, :n].astype("<u4")


def pack_r11(values: npt.ArrayLike) -> bytes:
    """UNORM11 values as R11_unorm_packed_align32: 11 bits each, LSB-first, in little-endian u32
    words, the last one zero-padded."""
    return _pack_rows(np.asarray(values, dtype=np.uint16).reshape(1, -1)).tobytes()


def unpack_r11(data: bytes, count: int) -> npt.NDArray[np.uint16]:
    """The first ``count`` values of R11_unorm_packed_align32 bytes."""
    words = np.concatenate([np.frombuffer(data, dtype="<u4").astype(np.uint64), [0]]).astype(np.uint64)
    bit = np.arange(count, dtype=np.uint64) * np.uint64(11)
    w = (bit >> np.uint64(5)).astype(np.intp)
    both = words[w] | (words[w + 1] << np.uint64(32))
    out: npt.NDArray[np.uint16] = ((both >> (bit & np.uint64(31))) & np.uint64(0x7FF)).astype(np.uint16)
    return out


def _mip_indices(level: int, layout: str) -> npt.NDArray[np.intp]:
    """Positions, in a level-``level`` triangle's values, of the MIP_LEVEL vertices in bird order."""
    step = 1 << (level - MIP_LEVEL)
    index = grid.umajor_vertex_index if layout == "umajor" else grid.bird_vertex_index
    return np.array([index(u * step, v * step, level) for u, v in grid.bird_vertices_table(MIP_LEVEL)], dtype=np.intp)


def mip_values(
    levels: npt.ArrayLike, values: npt.ArrayLike, layout: str = "bird"
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.uint16]]:
    """``(has_mip, rows)``: which triangles get a packed mip (level >= MIP_MIN_LEVEL) and, per
    triangle, its mip's 15 values (zeros without one), from the triangles' values back to back
    in ``layout`` order."""
    lv = np.asarray(levels, dtype=np.int64).reshape(-1)
    vals = np.asarray(values, dtype=np.uint16).reshape(-1)
    counts = (2**lv + 1) * (2**lv + 2) // 2
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.intp) if lv.size else np.zeros(0, np.intp)
    rows = np.zeros((lv.size, grid.vertex_count(MIP_LEVEL)), dtype=np.uint16)
    for level in sorted(set(lv.tolist())):
        if level >= MIP_MIN_LEVEL:
            tris = np.flatnonzero(lv == level)
            rows[tris] = vals[starts[tris, None] + _mip_indices(level, layout)[None, :]]
    return lv >= MIP_MIN_LEVEL, rows


def _mips(
    groups: list[tuple[int, int]], has_mip: npt.NDArray[np.bool_], rows: npt.NDArray[np.uint16]
) -> tuple[dict[str, Any], npt.NDArray[np.uint8]]:
    """The mip tables (for bary.build's ``arrays``) and the UncompressedMips bytes."""
    size = (rows.shape[1] * 11 + 31) // 32 * 4
    tri_mips = np.zeros(len(has_mip), dtype=bary.TRIANGLE_MIP_DTYPE)
    tri_mips["mip_offset"] = NO_MIP
    group_mips, chunks, done = [], [], 0
    for tf, tc in groups:
        mine = has_mip[tf : tf + tc]
        tri_mips["mip_offset"][tf : tf + tc][mine] = np.arange(int(mine.sum())) * size
        tri_mips["subdiv_level"][tf : tf + tc][mine] = MIP_LEVEL
        chunks.append(_pack_rows(rows[tf : tf + tc][mine]).tobytes())
        group_mips.append((done, len(chunks[-1])))
        done += len(chunks[-1])
    arrays = {"TriangleUncompressedMips": tri_mips, "GroupUncompressedMips": group_mips}
    return arrays, np.frombuffer(b"".join(chunks), np.uint8)


def compress_bary(
    data: bytes,
    *,
    mesh: npt.ArrayLike | None = None,
    min_psnr: float = 50.0,
    max_error: int | None = None,
    formats: str | None = None,
    lossless_boundary: bool = False,
    threads: int = 1,
    strategy: Literal["reference", "optimized"] = "optimized",
    mips: bool = False,
    cancel: CancelToken | None = None,
) -> tuple[bytes, dict[str, Any]]:
    """An uncompressed displacement ``.bary`` -> ``(DispC1 .bary bytes, stats)``; ``mips`` adds
    packed uncompressed mips (see the module's docstring); ``cancel`` stops it from another
    thread (:class:`~microbake.errors.Canceled`)."""
    try:
        f = bary.from_bytes(data)
    except bary.BaryError as e:
        raise DmmError(str(e)) from None
    t, layout = _read_uncompressed(f)
    count = len(t.levels)
    topo = _topology(f, count, None if mesh is None else np.asarray(mesh, dtype=np.uint32))
    try:
        out = dispc1.compress_mesh(
            topo,
            t.levels,
            t.values,
            layout=layout,  # type: ignore[arg-type]
            min_psnr=min_psnr,
            max_error=max_error,
            formats=formats,
            lossless_boundary=lossless_boundary,
            threads=threads,
            strategy=strategy,
            cancel=cancel,
        )
    except dispc1.DispC1Error as e:
        raise DmmError(str(e)) from None
    # Lay the triangles out per group: every group starts at a multiple of 128, and inside it
    # 128-byte formats sit at multiples of 128 (offsets relative to the group's valueFirst).
    buf = bytearray()
    groups, tris = [], []
    for gi, (tf, tc) in enumerate(t.groups):
        buf += bytes(-len(buf) % 128)
        start = len(buf)
        for k in range(tf, tf + tc):
            fmt, lv = int(out.block_formats[k]), int(t.levels[k])
            if dispc1.block_bytes(fmt) == 128:
                buf += bytes(-(len(buf) - start) % 128)
            size = dispc1.triangle_bytes(fmt, lv)
            tris.append((len(buf) - start, lv, fmt))
            buf += out.data[int(out.byte_offsets[k]) : int(out.byte_offsets[k]) + size]
        group_levels = t.levels[tf : tf + tc]
        lo, hi = (int(group_levels.min()), int(group_levels.max())) if tc else (0, 0)
        groups.append((tf, tc, start, len(buf) - start, lo, hi, t.bias[gi], t.scale[gi]))
    hist_entries: list[tuple[int, int, int]] = []
    group_hist: list[tuple[int, int]] = []
    for tf, tc in t.groups:
        h = _histogram(t.levels[tf : tf + tc].tolist(), out.block_formats[tf : tf + tc].tolist())
        group_hist.append((len(hist_entries), len(h)))
        hist_entries += h
    carried = _carried(f)
    arrays: dict[str, Any] = {}
    mip_bytes = 0
    if mips:
        arrays, mip_data = _mips(t.groups, *mip_values(t.levels, out.decoded, layout))
        carried["UncompressedMips"] = (F.R11_UNORM_PACKED_ALIGN32, mip_data)
        mip_bytes = int(mip_data.size)
    result = bary.build(
        values=np.frombuffer(bytes(buf), np.uint8),
        value_format=F.DISPC1_R11_UNORM_BLOCK,
        value_layout=bary.ValueLayout.BIRD_CURVE,
        value_frequency=bary.ValueFrequency.PER_VERTEX,
        groups=groups,
        triangles=tris,
        min_maxs=out.min_max,
        histogram_entries=hist_entries,
        group_histograms=group_hist,
        mesh=carried,
        arrays=arrays,
    )
    s = dispc1.stats(t.values, out.decoded, t.levels, len(buf), out.block_formats)
    s["edge_mismatches"], s["gate_failures"] = out.edge_mismatches, out.gate_failures
    if mips:
        s["mip_bytes"] = mip_bytes
    s["file_bytes"] = len(result)
    return result, s


def decompress_bary(data: bytes, *, layout: Literal["bird", "umajor"] = "bird", threads: int = 1) -> bytes:
    """A DispC1 ``.bary`` -> an R11_unorm_pack16 ``.bary`` (``layout`` order)."""
    try:
        f = bary.from_bytes(data)
    except bary.BaryError as e:
        raise DmmError(str(e)) from None
    vi, groups, tris, values = f.values_info, f.groups, f.triangles, f.values
    if vi is None or groups is None or tris is None or values is None or vi.format != F.DISPC1_R11_UNORM_BLOCK:
        raise DmmError("the input is not a DispC1-compressed displacement .bary")
    payload = np.asarray(values, dtype=np.uint8)
    levels = tris["subdiv_level"].astype(np.int64)
    offsets = np.zeros(len(tris), dtype=np.uint32)
    for g in groups:
        tf, tc = int(g["triangle_first"]), int(g["triangle_count"])
        offsets[tf : tf + tc] = tris["values_offset"][tf : tf + tc] + g["value_first"]
    decoded = dispc1.decompress_mesh(
        levels, payload.tobytes(), offsets, tris["block_format"], layout=layout, threads=threads
    )
    counts = np.array([grid.vertex_count(int(x)) for x in levels], dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)])
    out_groups, out_tris, min_max = [], [], []
    for g in groups:
        tf, tc = int(g["triangle_first"]), int(g["triangle_count"])
        first = int(starts[tf])
        for k in range(tf, tf + tc):
            out_tris.append((int(starts[k]) - first, int(levels[k]), 0))
            vals = decoded[starts[k] : starts[k + 1]]
            min_max.append((int(vals.min()), int(vals.max())))
        out_groups.append(
            (
                tf,
                tc,
                first,
                int(starts[tf + tc]) - first,
                int(g["min_subdiv_level"]),
                int(g["max_subdiv_level"]),
                tuple(g["float_bias"]),
                tuple(g["float_scale"]),
            )
        )
    return bary.build(
        values=decoded,
        value_format=F.R11_UNORM_PACK16,
        value_layout=bary.ValueLayout.UMAJOR if layout == "umajor" else bary.ValueLayout.BIRD_CURVE,
        value_frequency=bary.ValueFrequency.PER_VERTEX,
        groups=out_groups,
        triangles=out_tris,
        min_maxs=min_max,
        mesh=_carried(f),
    )
