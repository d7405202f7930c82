"""Uncompressed displacement .bary files for the DMM tests, built with microbake.bary."""

from __future__ import annotations

import numpy as np

from microbake import bary, grid


def grid_mesh(w: int, h: int) -> np.ndarray:
    tris = []
    for j in range(h):
        for i in range(w):
            a, b, c, d = j * (w + 1) + i, j * (w + 1) + i + 1, (j + 1) * (w + 1) + i + 1, (j + 1) * (w + 1) + i
            tris += [(a, b, c), (a, c, d)]
    return np.array(tris, dtype=np.uint32)


def field(indices: np.ndarray, w: int, level: int, layout: str, kind: str = "detail") -> list[np.ndarray]:
    """Per triangle, vertex values in [0, 1] from one function of position (watertight)."""
    out = []
    n = 1 << level
    uv = (
        grid.bird_vertices_table(level)
        if layout == "bird"
        else np.array([grid.umajor_vertex(i, level) for i in range(grid.vertex_count(level))])
    ).astype(np.int64)
    wgt = np.stack([n - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)
    for tri in indices.tolist():
        corners = np.array([(c % (w + 1), c // (w + 1)) for c in tri], dtype=np.float64)
        pos = wgt @ corners / n
        x, y = pos[:, 0], pos[:, 1]
        v = 0.5 + 0.3 * np.sin(1.9 * x) * np.cos(1.4 * y)
        if kind == "detail":
            v = v + 0.02 * np.sin(29 * x) * np.sin(23 * y)
        if kind == "noise":
            v = ((np.rint(x * 32) * 73856093).astype(np.int64) ^ (np.rint(y * 32) * 19349663).astype(np.int64)) % 2048
            v = v / 2047.0
        out.append(np.clip(v, 0, 1))
    return out


def displacement_bary(
    w: int = 4,
    h: int = 4,
    level: int = 5,
    fmt: int = bary.Format.R11_UNORM_PACK16,
    layout: str = "bird",
    kind: str = "detail",
    with_indices: bool = True,
    bias: float = 0.0,
    scale: float = 1.0,
    levels: np.ndarray | None = None,
) -> tuple[bytes, np.ndarray]:
    indices = grid_mesh(w, h)
    lv = np.full(len(indices), level) if levels is None else levels
    per_tri = []
    for t, tri_level in enumerate(lv.tolist()):
        per_tri.append(field(indices[t : t + 1], w, tri_level, layout, kind)[0])
    unit = np.concatenate(per_tri)
    if fmt == bary.Format.R11_UNORM_PACK16:
        values = np.rint(unit * 2047).astype(np.uint16)
    elif fmt == bary.Format.R16_UNORM:
        values = np.rint(unit * 65535).astype(np.uint16)
    elif fmt == bary.Format.R8_UNORM:
        values = np.rint(unit * 255).astype(np.uint8)
    else:
        values = ((unit * 3.0 - 1.0 - bias) / scale).astype(np.float32)  # real = v * scale + bias, in [-1, 2]
    counts = [grid.vertex_count(int(x)) for x in lv]
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])
    tris = [(int(o), int(x), 0) for o, x in zip(offsets, lv, strict=True)]
    groups = [(0, len(tris), 0, int(sum(counts)), int(lv.min()), int(lv.max()), (bias, 0, 0, 0), (scale, 1, 1, 1))]
    mm = [(per.min(), per.max()) for per in np.split(values, np.cumsum(counts)[:-1])]
    mesh = {"MeshTriangleIndices": (bary.Format.R32_UINT, indices.reshape(-1))} if with_indices else {}
    data = bary.build(
        values=values,
        value_format=fmt,
        value_layout=bary.ValueLayout.BIRD_CURVE if layout == "bird" else bary.ValueLayout.UMAJOR,
        value_frequency=bary.ValueFrequency.PER_VERTEX,
        groups=groups,
        triangles=tris,
        min_maxs=mm,
        mesh=mesh,
    )
    return data, indices
