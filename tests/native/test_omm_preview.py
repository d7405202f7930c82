"""The native OMM preview (omm_preview.h): the pixels of the Python loop it replaced, an
independent slow rasteriser of the documented rule on small cases, threads, bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from microbake import _native, omm, omm_assets

ASSETS = Path(__file__).resolve().parents[3] / "shared" / "assets" / "omm"
GVF = ASSETS / "GlassVaseFlowers" / "glTF" / "GlassVaseFlowers.gltf"
COLOURS = {
    0: (0, 0, 0, 0),
    1: (20, 20, 20, 255),
    2: (240, 240, 240, 255),
    3: (235, 120, 30, 255),
    4: (40, 130, 235, 255),
}


def python_loop_preview(asset: omm_assets.AssetBake, size: int) -> np.ndarray:
    """The per-triangle numpy loop render_preview was before it went native (kept verbatim in
    substance): the reference for 'the same image'."""
    palette = np.array([COLOURS[k] for k in (1, 2, 3, 4)], np.uint8)
    img = np.zeros((size, size, 4), np.uint8)
    for p in asset.primitives:
        b = p.bake
        uv = p.uvs.astype(np.float64)
        for t, tri in enumerate(p.indices):
            q = uv[tri]
            if not np.all(np.isfinite(q)):
                continue
            q = q - np.floor(q.mean(axis=0))
            px = q * size
            x0, y0 = np.floor(px.min(axis=0)).astype(int)
            x1, y1 = np.ceil(px.max(axis=0)).astype(int)
            x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, size), min(y1, size)
            if x0 >= x1 or y0 >= y1:
                continue
            gx, gy = np.meshgrid(np.arange(x0, x1) + 0.5, np.arange(y0, y1) + 0.5)
            e1, e2 = px[1] - px[0], px[2] - px[0]
            det = e1[0] * e2[1] - e1[1] * e2[0]
            if det == 0:
                continue
            rx, ry = gx - px[0, 0], gy - px[0, 1]
            bu = (rx * e2[1] - ry * e2[0]) / det
            bv = (e1[0] * ry - e1[1] * rx) / det
            inside = (bu >= 0) & (bv >= 0) & (bu + bv <= 1)
            if not inside.any():
                continue
            cells = np.asarray(
                _native.grid_bird_triangles_at(
                    bu[inside].astype(np.float32), bv[inside].astype(np.float32), int(b.levels[t])
                )
            )
            img[gy[inside].astype(int), gx[inside].astype(int)] = palette[b.states(t)[cells]]
    return img


@pytest.fixture(scope="module")
def gvf() -> dict[str, omm_assets.AssetBake]:
    return {
        "l4": omm_assets.bake_asset(GVF, level=4),
        "l6_2state": omm_assets.bake_asset(GVF, level=6, format=2),
        "blend_l3": omm_assets.bake_asset(GVF, level=3, include_blend=True),  # two primitives, overlapping
        "auto": omm_assets.bake_asset(GVF, auto=True, max_level=8),  # levels above the table levels
    }


@pytest.mark.parametrize(("name", "size"), [("l4", 256), ("l6_2state", 97), ("blend_l3", 256), ("auto", 131)])
def test_the_image_of_the_python_loop(gvf, name, size):
    want = python_loop_preview(gvf[name], size)
    got = omm_assets.render_preview(gvf[name], size=size)
    assert got.shape == (size, size, 4) and got.dtype == np.uint8
    assert np.array_equal(got, want), int((got != want).any(axis=2).sum())


@pytest.mark.parametrize("threads", [2, 3, 8])
def test_the_image_does_not_depend_on_the_thread_count(gvf, threads):
    for asset in gvf.values():
        one = omm_assets.render_preview(asset, size=200)
        assert np.array_equal(omm_assets.render_preview(asset, size=200, threads=threads), one)


# ---- an independent rasteriser of the rule in omm_preview.h, in plain Python ------------------
def bird_cells(level: int) -> dict[tuple[int, int, int], int]:
    """(u, v, upper) grid cell -> bird index, by the recursive split of bird-curve.md."""
    n = 1 << level
    out: dict[tuple[int, int, int], int] = {}

    def split(w, u, v, depth, index):
        if depth == level:
            corners = {w, u, v}
            a, b = min(c[0] for c in corners), min(c[1] for c in corners)
            out[(a, b, 0 if (a, b) in corners else 1)] = index
            return
        mid = lambda p, q: ((p[0] + q[0]) // 2, (p[1] + q[1]) // 2)  # noqa: E731
        uw, uv, vw = mid(u, w), mid(u, v), mid(v, w)
        for k, child in enumerate(((w, uw, vw), (vw, uv, uw), (uw, u, uv), (uv, vw, v))):
            split(*child, depth + 1, index * 4 + k)

    split((0, 0), (n, 0), (0, n), 0, 0)
    return out


def cell_at(u: float, v: float, level: int) -> tuple[int, int, int]:
    """The cell of bird_triangle_at's rule, in float32: clamp to the triangle, floor, the
    upper cell when the fractions add up to more than 1."""
    f = np.float32
    uu, vv = max(f(u), f(0)), max(f(v), f(0))
    if uu + vv > f(1):
        s = uu + vv
        uu, vv = uu / s, vv / s
    n = 1 << level
    fu, fv = uu * f(n), vv * f(n)
    iu = min(int(fu), n - 1)
    iv = min(int(fv), n - 1 - iu)
    upper = int(iu + iv <= n - 2 and (fu - f(iu)) + (fv - f(iv)) > f(1))
    return iu, iv, upper


def slow_preview(prims, size: int) -> np.ndarray:
    """prims: (indices (T, 3), uvs (V, 2), per triangle either ('special', state) or
    ('block', level, states in bird order)). Returns size x size of 0 / 1 + state."""
    img = np.zeros((size, size), np.uint8)
    for indices, uvs, blocks in prims:
        for t, tri in enumerate(indices):
            q = [(float(uvs[i][0]), float(uvs[i][1])) for i in tri]
            if not all(math.isfinite(c) for p in q for c in p):
                continue
            tile = [math.floor((q[0][a] + q[1][a] + q[2][a]) / 3.0) for a in (0, 1)]
            px = [((p[0] - tile[0]) * size, (p[1] - tile[1]) * size) for p in q]
            e1 = (px[1][0] - px[0][0], px[1][1] - px[0][1])
            e2 = (px[2][0] - px[0][0], px[2][1] - px[0][1])
            det = e1[0] * e2[1] - e1[1] * e2[0]
            if det == 0:
                continue
            for y in range(size):
                for x in range(size):
                    rx, ry = (x + 0.5) - px[0][0], (y + 0.5) - px[0][1]
                    u = (rx * e2[1] - ry * e2[0]) / det
                    v = (e1[0] * ry - e1[1] * rx) / det
                    if u >= 0 and v >= 0 and u + v <= 1:
                        if blocks[t][0] == "special":
                            state = blocks[t][1]
                        else:
                            _, level, states = blocks[t]
                            state = states[bird_cells(level)[cell_at(u, v, level)]]
                        img[y, x] = 1 + state
    return img


def pack(blocks, fmt: int):
    """(array bytes, descriptor bytes, OMM indices) of the blocks: one record each, offsets in order."""
    array, desc, idx = bytearray(), bytearray(), []
    bits = 1 if fmt == 1 else 2
    for b in blocks:
        if b[0] == "special":
            idx.append(-1 - b[1])
            continue
        _, level, states = b
        n = max(1, (4**level) * bits // 8)
        block = bytearray(n)
        for i, s in enumerate(states):
            block[(i * bits) // 8] |= int(s) << ((i * bits) % 8)
        desc += np.array([(len(array), level, fmt)], omm.DESCRIPTOR_DTYPE).tobytes()
        idx.append(len(desc) // 8 - 1)
        array += block
    return bytes(array), bytes(desc), np.array(idx, np.int32)


def native(prims, size: int, fmt: int, threads: int = 1) -> np.ndarray:
    args = []
    for indices, uvs, blocks in prims:
        array, desc, idx = pack(blocks, fmt)
        args.append(
            (
                np.asarray(indices, np.uint32).reshape(-1),
                np.asarray(uvs, np.float32).reshape(-1),
                idx,
                np.frombuffer(desc, np.uint8),
                np.frombuffer(array, np.uint8),
            )
        )
    return np.asarray(_native.omm_render_preview(args, size, threads))


def random_case(rng: np.random.Generator, fmt: int, triangles: int):
    """Triangles over a few tiles (so the tile shift matters), some overlapping, a degenerate
    one and one with a NaN UV; blocks of levels 0..3 with random states, and special indices."""
    uvs = rng.uniform(-1.3, 2.2, (3 * triangles, 2)).astype(np.float32)
    uvs[3:6] = uvs[0:3] + np.float32(0.05)  # an overlap
    uvs[8] = uvs[7]  # a degenerate triangle (two equal corners)
    uvs[10, 1] = np.nan
    if triangles > 4:
        uvs[12:15] = uvs[0:3]  # the same UV triangle again, later: it hides the first one entirely
    indices = np.arange(3 * triangles).reshape(-1, 3)
    states = [0, 1] if fmt == 1 else [0, 1, 2, 3]
    blocks = []
    for _ in range(triangles):
        if rng.random() < 0.25:
            blocks.append(("special", int(rng.choice(states))))
        else:
            level = int(rng.integers(0, 4))
            blocks.append(("block", level, [int(rng.choice(states)) for _ in range(4**level)]))
    return indices, uvs, blocks


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("fmt", [1, 2])
def test_an_independent_slow_rasteriser_on_small_cases(seed, fmt):
    rng = np.random.default_rng(100 + seed)
    prims = [random_case(rng, fmt, 6), random_case(rng, fmt, 4)]  # two primitives: the second on top
    prims[1][1][9:12] = prims[0][1][3:6]  # a triangle of the first primitive again in the second
    size = int(rng.integers(9, 24))
    want = slow_preview(prims, size)
    assert (want > 0).sum() > 10  # the case draws something
    got = native(prims, size, fmt)
    assert np.array_equal(got, want), np.argwhere(got != want)[:10].tolist()
    assert np.array_equal(native(prims, size, fmt, threads=4), want)


def test_pixel_centres_on_shared_edges_and_corners():
    """Two triangles sharing the diagonal of the unit square at size 4: the centres on the
    diagonal belong to both (edges count) and show the later one."""
    uvs = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], np.float32)
    prims = [(np.array([[0, 1, 2], [3, 2, 1]]), uvs, [("special", 0), ("special", 1)])]
    img = native(prims, 4, 2)
    # centre (x + 0.5, y + 0.5) / 4 is below the diagonal u + v = 1 when x + y < 3, on it when x + y == 3
    want = np.array([[1 if x + y < 3 else 2 for x in range(4)] for y in range(4)], np.uint8)
    assert np.array_equal(img, want)
    assert np.array_equal(img, slow_preview(prims, 4))


def test_a_uv_triangle_of_another_tile_lands_in_the_unit_square():
    uvs = np.array([[3.0, -2.0], [4.0, -2.0], [3.0, -1.0]], np.float32)  # tile (3, -2)
    same = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], np.float32)
    blocks = [("block", 1, [0, 1, 2, 3])]
    assert np.array_equal(native([([[0, 1, 2]], uvs, blocks)], 16, 2), native([([[0, 1, 2]], same, blocks)], 16, 2))


def test_bad_input_is_refused():
    ok = (np.zeros(3, np.uint32), np.zeros(6, np.float32), np.array([-1], np.int32), np.zeros(0, np.uint8))
    empty = np.zeros(0, np.uint8)
    with pytest.raises(ValueError, match="preview size"):
        _native.omm_render_preview([(*ok, empty)], 0, 1)
    with pytest.raises(ValueError, match="preview size"):
        _native.omm_render_preview([(*ok, empty)], _native.MAX_PREVIEW_SIZE + 1, 1)
    with pytest.raises(ValueError, match="outside the UV array"):
        _native.omm_render_preview([(np.array([0, 1, 3], np.uint32), *ok[1:], empty)], 8, 1)
    with pytest.raises(ValueError, match="OMM index"):
        _native.omm_render_preview([(ok[0], ok[1], np.array([0], np.int32), ok[3], empty)], 8, 1)
    with pytest.raises(ValueError, match="OMM index"):
        _native.omm_render_preview([(ok[0], ok[1], np.array([-5], np.int32), ok[3], empty)], 8, 1)
    desc = np.frombuffer(np.array([(0, 2, 2)], omm.DESCRIPTOR_DTYPE).tobytes(), np.uint8)
    with pytest.raises(ValueError, match="descriptor"):  # a level-2 block needs 4 bytes
        _native.omm_render_preview([(ok[0], ok[1], np.array([0], np.int32), desc, np.zeros(3, np.uint8))], 8, 1)
    with pytest.raises(ValueError, match="3 entries per triangle"):
        _native.omm_render_preview([(np.zeros(4, np.uint32), *ok[1:], empty)], 8, 1)
    with pytest.raises(omm.OmmError, match="preview size"):
        omm_assets.render_preview(omm_assets.bake_asset(GVF, level=0), size=0)
