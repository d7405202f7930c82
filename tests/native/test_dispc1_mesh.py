"""The DispC1 mesh codec: watertight across edges, deterministic for any thread count."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from microbake import dispc1, grid


def quad_grid(w: int, h: int, rng: np.random.Generator, rotate: bool) -> np.ndarray:
    tris = []
    for j in range(h):
        for i in range(w):
            a, b, c, d = j * (w + 1) + i, j * (w + 1) + i + 1, (j + 1) * (w + 1) + i + 1, (j + 1) * (w + 1) + i
            for t in ((a, b, c), (a, c, d)):
                k = int(rng.integers(3)) if rotate else 0  # rotating the corners keeps the winding
                tris.append(t[k:] + t[:k])
    return np.array(tris, dtype=np.uint32)


def edges_of(indices: np.ndarray) -> dict[tuple[int, int], list[tuple[int, int]]]:
    out: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for t, tri in enumerate(indices.tolist()):
        for e in range(3):
            a, b = tri[e], tri[(e + 1) % 3]
            out.setdefault((min(a, b), max(a, b)), []).append((t, e))
    return out


def sanitize(levels: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Lower the finer side until neighbours differ by at most one level (watertightness.md)."""
    lv = levels.copy()
    pairs = [(p[0][0], p[1][0]) for p in edges_of(indices).values() if len(p) == 2]
    changed = True
    while changed:
        changed = False
        for a, b in pairs:
            if lv[a] > lv[b] + 1:
                lv[a], changed = lv[b] + 1, True
            elif lv[b] > lv[a] + 1:
                lv[b], changed = lv[a] + 1, True
    return lv


def edge_bird(level: int, e: int) -> list[int]:
    n = 1 << level
    pts = (
        [(i, 0) for i in range(n + 1)]
        if e == 0
        else [(n - i, i) for i in range(n + 1)]
        if e == 1
        else [(0, n - i) for i in range(n + 1)]
    )
    return [grid.bird_vertex_index(u, v, level) for u, v in pts]


def edge_mismatches(indices: np.ndarray, levels: np.ndarray, decoded: np.ndarray) -> int:
    """Coincident micro-vertices of neighbours that decode differently (bird-order values)."""
    starts = np.concatenate([[0], np.cumsum([grid.vertex_count(int(x)) for x in levels])])
    bad = 0
    for (_, _), sides in edges_of(indices).items():
        if len(sides) != 2:
            continue
        (t0, e0), (t1, e1) = sorted(sides, key=lambda s: levels[s[0]])
        l0, l1 = int(levels[t0]), int(levels[t1])
        assert l1 - l0 <= 1
        a0 = indices[t0][e0]
        v0 = [decoded[starts[t0] + i] for i in edge_bird(l0, e0)]
        v1 = [decoded[starts[t1] + i] for i in edge_bird(l1, e1)]
        if indices[t1][e1] != a0:
            v1 = v1[::-1]
        step = 2 if l1 > l0 else 1
        bad += sum(x != y for x, y in zip(v0, v1[::step], strict=True))
    return bad


def mesh_values(indices: np.ndarray, levels: np.ndarray, w: int, rng: np.random.Generator, kind: str) -> np.ndarray:
    """Each triangle's values from one function of the micro-vertex position, so shared
    micro-vertices start out equal (a watertight input): smooth, detail or white noise."""
    phase = rng.random(2) * 6
    out = []
    for tri, lv in zip(indices.tolist(), levels.tolist(), strict=True):
        corners = np.array([(c % (w + 1), c // (w + 1)) for c in tri], dtype=np.int64)
        uv = grid.bird_vertices_table(lv).astype(np.int64)
        n = 1 << lv
        wgt = np.stack([n - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)
        pos = (wgt @ corners) * (32 // n)  # integer positions on the finest (level 5) lattice
        x, y = pos[:, 0] / 32.0, pos[:, 1] / 32.0
        if kind == "noise":
            v = ((pos[:, 0] * 73856093) ^ (pos[:, 1] * 19349663) ^ int(phase[0] * 1000)) % 2048
        else:
            v = 1024 + 600 * np.sin(1.7 * x + phase[0]) * np.cos(1.3 * y + phase[1])
            if kind == "detail":
                v = v + 40 * np.sin(23 * x) * np.sin(19 * y) + ((pos[:, 0] * 31 + pos[:, 1] * 17) % 9) - 4
        out.append(np.clip(v, 0, 2047).astype(np.uint16))
    return np.concatenate(out)


@st.composite
def meshes(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, object]]:
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    w, h = draw(st.integers(1, 4)), draw(st.integers(1, 4))
    indices = quad_grid(w, h, rng, rotate=draw(st.booleans()))
    levels = sanitize(rng.integers(0, 6, len(indices)), indices)
    values = mesh_values(indices, levels, w, rng, draw(st.sampled_from(["smooth", "detail", "noise"])))
    opts: dict[str, object] = {
        "min_psnr": draw(st.sampled_from([30.0, 40.0, 50.0, 60.0])),
        "formats": draw(st.sampled_from([None, "lvl5,lvl4,lvl3", "lvl5,lvl3", "lvl4,lvl3"])),
        "lossless_boundary": draw(st.sampled_from([False, True, "even"])),
        "strategy": draw(st.sampled_from(["reference", "optimized"])),
    }
    return indices, levels, values, opts


@given(meshes())
@settings(max_examples=60, deadline=None)
def test_no_edge_mismatch_after_compress_decompress(case: tuple[np.ndarray, np.ndarray, np.ndarray, dict]) -> None:
    indices, levels, values, opts = case
    out = dispc1.compress_mesh(indices, levels, values, **opts)  # type: ignore[arg-type]
    assert out.edge_mismatches == 0
    decoded = dispc1.decompress_mesh(levels, out.data, out.byte_offsets, out.block_formats)
    assert np.array_equal(decoded, out.decoded)
    assert edge_mismatches(indices, levels, decoded) == 0
    # layout: offsets in order, 128-byte formats on multiples of 128
    for t in range(len(levels)):
        if dispc1.block_bytes(int(out.block_formats[t])) == 128:
            assert out.byte_offsets[t] % 128 == 0
    sizes = [dispc1.triangle_bytes(int(f), int(lv)) for f, lv in zip(out.block_formats, levels, strict=True)]
    assert len(out.data) == int(out.byte_offsets[-1]) + sizes[-1]
    if opts["lossless_boundary"] is True:
        for sides in edges_of(indices).values():
            if len(sides) == 1:
                t, e = sides[0]
                start = sum(grid.vertex_count(int(x)) for x in levels[:t])
                for i in edge_bird(int(levels[t]), e):
                    assert decoded[start + i] == values[start + i]


def test_output_does_not_depend_on_thread_count() -> None:
    rng = np.random.default_rng(3)
    indices = quad_grid(8, 8, rng, rotate=True)
    levels = sanitize(rng.integers(3, 6, len(indices)), indices)
    values = mesh_values(indices, levels, 8, rng, "detail")
    one = dispc1.compress_mesh(indices, levels, values, threads=1)
    two = dispc1.compress_mesh(indices, levels, values, threads=2)
    eight = dispc1.compress_mesh(indices, levels, values, threads=8)
    assert one.data == two.data == eight.data
    assert np.array_equal(one.block_formats, two.block_formats)
    assert np.array_equal(one.decoded, eight.decoded)


def test_level_jump_is_rejected_with_the_triangles() -> None:
    indices = quad_grid(2, 1, np.random.default_rng(0), rotate=False)  # triangles 0-1, 1-2, 2-3 share edges
    levels = np.array([1, 3, 3, 3])
    values = mesh_values(indices, levels, 2, np.random.default_rng(0), "smooth")
    with pytest.raises(dispc1.DispC1Error, match=r"more than one subdivision level: \(0, 1\)"):
        dispc1.compress_mesh(indices, levels, values)


def test_max_error_gate() -> None:
    rng = np.random.default_rng(5)
    indices = quad_grid(4, 4, rng, rotate=False)
    levels = np.full(len(indices), 5)
    values = mesh_values(indices, levels, 4, rng, "detail")
    for limit in (0, 3, 20):
        out = dispc1.compress_mesh(indices, levels, values, max_error=limit)
        assert int(np.abs(out.decoded.astype(int) - values).max()) <= limit
        assert out.gate_failures == 0
    lossless = dispc1.compress_mesh(indices, levels, values, max_error=0)
    assert np.array_equal(lossless.decoded, values)


def test_psnr_gate_and_compact_formats_first() -> None:
    rng = np.random.default_rng(9)
    indices = quad_grid(4, 4, rng, rotate=False)
    levels = np.full(len(indices), 5)
    smooth = mesh_values(indices, levels, 4, rng, "smooth")
    out = dispc1.compress_mesh(indices, levels, smooth, min_psnr=50)
    assert set(out.block_formats.tolist()) == {3}  # smooth data fits the most compact format
    noise = mesh_values(indices, levels, 4, rng, "noise")
    out = dispc1.compress_mesh(indices, levels, noise, min_psnr=50)
    assert set(out.block_formats.tolist()) == {1}  # white noise needs the lossless one
    assert np.array_equal(out.decoded, noise)
    s = dispc1.stats(noise, out.decoded, levels, len(out.data), out.block_formats)
    assert s["max_error"] == 0 and s["bytes_per_micro_triangle"] == 1.0


@given(st.integers(0, 2**32 - 1), st.sampled_from(["reference", "optimized"]), st.sampled_from([30.0, 50.0]))
@settings(max_examples=40, deadline=None)
def test_inputs_that_disagree_on_shared_vertices_still_decode_watertight(seed: int, strategy: str, psnr: float) -> None:
    rng = np.random.default_rng(seed)
    indices = quad_grid(3, 3, rng, rotate=True)
    levels = sanitize(rng.integers(2, 6, len(indices)), indices)
    values = np.concatenate([rng.integers(0, 2048, grid.vertex_count(int(lv))) for lv in levels]).astype(np.uint16)
    out = dispc1.compress_mesh(indices, levels, values, min_psnr=psnr, strategy=strategy)  # type: ignore[arg-type]
    assert out.edge_mismatches == 0
    assert edge_mismatches(indices, levels, out.decoded) == 0


def banded_grid(n: int, bands: list[int], kind: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An n x n quad grid whose columns cycle through `bands` levels, values from one function of
    position (as bench/dispc1/bench.py): smooth, detail (+ fine sine and grain) or white noise."""
    indices = quad_grid(n, n, np.random.default_rng(0), rotate=False)
    levels = np.array([bands[(t // 2) % n % len(bands)] for t in range(len(indices))])
    out = []
    corners = np.stack([indices % (n + 1), indices // (n + 1)], axis=-1).astype(np.int64)
    for t, lv in enumerate(levels.tolist()):
        m = 1 << lv
        uv = grid.bird_vertices_table(lv).astype(np.int64)
        pos = np.stack([m - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1) @ corners[t]
        ipos, x, y = pos * (32 // m), pos[:, 0] / (m * n), pos[:, 1] / (m * n)
        v = (
            1024
            + 500 * np.sin(2 * np.pi * (1.3 * x + 0.2)) * np.cos(2 * np.pi * 1.1 * y)
            + 250 * np.sin(2 * np.pi * (2.7 * x + 3.1 * y))
        )
        if kind == "detail":
            v = (
                v
                + 60 * np.sin(2 * np.pi * 37 * x) * np.sin(2 * np.pi * 41 * y)
                + ((ipos[:, 0] * 92821 + ipos[:, 1] * 68917) % 9)
                - 4
            )
        elif kind == "noise":
            v = ((ipos[:, 0] * 73856093) ^ (ipos[:, 1] * 19349663)) % 2048
        out.append(np.clip(np.rint(v), 0, 2047).astype(np.uint16))
    return indices, levels, np.concatenate(out)


def psnr(values: np.ndarray, decoded: np.ndarray) -> float:
    mse = float(((decoded.astype(np.int64) - values) ** 2).mean())
    return 10 * np.log10(2048**2 / mse) if mse else float("inf")


@pytest.mark.parametrize("bands", [[3, 4, 5, 5, 4, 3], [3, 4, 5, 4], [2, 3, 4, 5, 4, 3], [4, 5], [5]])
@pytest.mark.parametrize("kind", ["smooth", "detail", "noise"])
@pytest.mark.parametrize("min_psnr", [40.0, 50.0, 60.0])
def test_never_worse_than_the_reference_rule_at_its_bytes(bands: list[int], kind: str, min_psnr: float) -> None:
    # The optimized strategy takes the formats NVIDIA's rule takes (no more bytes) and codes them
    # at least as well. Before, a better encoding alone let a triangle pass lvl5 just inside the
    # gate: 0.3 % fewer bytes, 1.25 dB and a max error of 21 (not 2) lost on the 3/4/5/5/4/3 grid.
    indices, levels, values = banded_grid(16, bands, kind)
    ref = dispc1.compress_mesh(indices, levels, values, min_psnr=min_psnr, strategy="reference")
    opt = dispc1.compress_mesh(indices, levels, values, min_psnr=min_psnr)
    assert len(opt.data) <= len(ref.data)
    assert psnr(values, opt.decoded) >= psnr(values, ref.decoded)
    assert opt.edge_mismatches == 0 and ref.edge_mismatches == 0
