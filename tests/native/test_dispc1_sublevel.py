"""Sub-level DispC1 blocks (a triangle's level below its block format's): every (format, level)
pair encodes to what NVIDIA's sub-level rule decodes (shared/spec/dispc1.md), and the mesh
codec writes one only where no allowed format has the triangle's level."""

from __future__ import annotations

import numpy as np
import pytest

from microbake import bary, dispc1, dmm, grid

from ..dmm_fixtures import displacement_bary
from .test_dispc1_mesh import edge_mismatches, mesh_values, quad_grid, sanitize

# (format, level) below the format's block level
PAIRS = [(1, 0), (1, 1), (1, 2), (2, 0), (2, 1), (2, 2), (2, 3), (3, 0), (3, 1), (3, 2), (3, 3), (3, 4)]
# The spec's tables, written out independently of the codec: correction widths and section starts
# per format and level, and the shift fields a decoder reads at a sub-level L (bits relative to S).
WIDTH = {2: [11, 11, 11, 10, 5], 3: [11, 11, 8, 4, 2, 1]}
START = {2: [0, 33, 66, 165, 465], 3: [0, 33, 66, 138, 258, 474]}
SUB_SHIFTS = {(3, 4): [(1, [58, 59, 60, 61]), (3, [46, 49, 52, 55])]}  # lvl4's level-3 and level-4 fields


def read_bits(fmt: int, level: int) -> set[int]:
    """Stream bits a decoder reads for a block of `fmt` in a triangle of `level` < its block level."""
    if fmt == 1:
        return set(range(11 * grid.vertex_count(level)))
    bits: set[int] = set()
    for lv in range(level + 1):
        new = grid.vertex_count(lv) - (grid.vertex_count(lv - 1) if lv else 0)
        start, width = START[fmt][lv], WIDTH[fmt][lv]
        bits |= set(range(start, start + new * width))
    s = 8 * 128 - 64
    for width, fields in SUB_SHIFTS.get((fmt, level), []):
        for f in fields:
            bits |= set(range(s + f, s + f + width))
    return bits


def patterns(level: int, rng: np.random.Generator) -> list[np.ndarray]:
    n = grid.vertex_count(level)
    uv = grid.bird_vertices_table(level).astype(np.float64) / (1 << level)
    smooth = 1024 + 700 * np.sin(2.1 * uv[:, 0] + 0.3) * np.cos(1.7 * uv[:, 1])
    detail = smooth + 60 * np.sin(37 * uv[:, 0]) * np.sin(31 * uv[:, 1]) + rng.integers(-4, 5, n)
    wrap = np.where(rng.random(n) < 0.5, rng.integers(0, 40, n), rng.integers(2008, 2048, n))
    return [
        np.clip(smooth, 0, 2047).astype(np.uint16),
        np.clip(detail, 0, 2047).astype(np.uint16),
        rng.integers(0, 2048, n).astype(np.uint16),
        wrap.astype(np.uint16),
        np.full(n, 1234, np.uint16),
    ]


@pytest.mark.parametrize(("fmt", "level"), PAIRS)
@pytest.mark.parametrize("strategy", ["reference", "optimized"])
def test_sublevel_block_decodes_as_encoded(fmt: int, level: int, strategy: str) -> None:
    rng = np.random.default_rng(fmt * 16 + level)
    read = read_bits(fmt, level)
    for values in patterns(level, rng):
        block, decoded, sse = dispc1.encode_block(fmt, level, values, strategy)  # type: ignore[arg-type]
        assert len(block) == dispc1.block_bytes(fmt)
        # what it reports is what NVIDIA's rule decodes
        assert np.array_equal(dispc1.decode_block(fmt, block, level), decoded)
        assert np.array_equal(dispc1.decode_triangle(fmt, level, block), decoded)
        assert sse == int(((decoded.astype(np.int64) - values) ** 2).sum())
        # zeros in every bit the decoder ignores at this level
        x = int.from_bytes(block, "little")
        stray = [b for b in range(8 * len(block)) if (x >> b) & 1 and b not in read]
        assert stray == [], (fmt, level, stray[:5])
        if fmt == 1 or (level <= 2 and fmt == 2):
            assert sse == 0  # 11-bit corrections (or lvl3 values) at every level read: lossless


def test_lvl5_at_level4_uses_lvl4_shift_fields() -> None:
    # A level-4 white-noise triangle needs the largest shifts the level-4 rule allows: level 3
    # reads 1-bit shifts and level 4 3-bit shifts, in lvl4's fields; lvl5's own fields stay 0.
    rng = np.random.default_rng(3)
    values = rng.integers(0, 2048, grid.vertex_count(4)).astype(np.uint16)
    block, decoded, _ = dispc1.encode_block(3, 4, values, "reference")
    x = int.from_bytes(block, "little")
    s = 8 * 128 - 64
    level4_shifts = [(x >> (s + p)) & 7 for p in (46, 49, 52, 55)]
    assert max(level4_shifts) == 7
    level3_shifts = [(x >> (s + p)) & 1 for p in (58, 59, 60, 61)]
    assert max(level3_shifts) == 1
    # the same bits read with lvl5's own level-4 rule would be different shifts: the old reading
    # decodes other values
    full = dispc1.decode_block(3, block)  # the block read as a level-5 block
    assert not np.array_equal(full[: grid.vertex_count(4)], decoded)


def mixed_mesh(kind: str, seed: int = 1, w: int = 6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    indices = quad_grid(w, w, rng, rotate=True)
    band = [2, 3, 4, 5, 4, 3]
    levels = sanitize(np.array([band[(t // 2) % w] for t in range(len(indices))]), indices)
    return indices, levels, mesh_values(indices, levels, w, rng, kind)


@pytest.mark.parametrize("formats", ["lvl5,lvl3", "lvl5,lvl4", "lvl5", "lvl4", "lvl5,lvl4,lvl3", "lvl4,lvl3"])
@pytest.mark.parametrize("kind", ["smooth", "detail", "noise"])
def test_mesh_writes_sublevel_blocks_only_without_the_own_level_format(formats: str, kind: str) -> None:
    indices, levels, values = mixed_mesh(kind)
    mask = dispc1.parse_formats(formats)
    allowed = {dispc1.block_level(f) for f in (1, 2, 3) if mask >> f & 1}
    out = dispc1.compress_mesh(indices, levels, values, formats=formats, min_psnr=50)
    decoded = dispc1.decompress_mesh(levels, out.data, out.byte_offsets, out.block_formats)
    assert np.array_equal(decoded, out.decoded)  # reported = NVIDIA's decode
    assert out.edge_mismatches == 0 and edge_mismatches(indices, levels, decoded) == 0
    starts = np.concatenate([[0], np.cumsum([grid.vertex_count(int(x)) for x in levels])])
    for t, (f, lv) in enumerate(zip(out.block_formats.tolist(), levels.tolist(), strict=True)):
        tri = decoded[starts[t] : starts[t + 1]]
        assert (tri.min(), tri.max()) == tuple(out.min_max[t])
        own = 3 if lv <= 3 else lv
        if own in allowed:
            assert dispc1.block_level(f) <= max(lv, 3), (t, lv, f)  # never a sub-level block
        elif lv < dispc1.block_level(f) and lv <= 3:
            assert f == (2 if 4 in allowed else 3)  # lvl4 has the wider fields of the two


def test_dmm_lvl5_lvl3_file_is_strictly_valid_and_reports_what_decodes() -> None:
    band = [3, 4, 5, 4]
    levels = np.array([band[i] for _ in range(4) for i in range(4) for _ in range(2)])
    data, _ = displacement_bary(level=4, levels=levels, kind="smooth")
    out, stats = dmm.compress_bary(data, formats="lvl5,lvl3", min_psnr=40)
    assert bary.validate(out) == []
    assert stats["edge_mismatches"] == 0
    used = {(h["subdiv_level"], h["block_format"]) for h in stats["histogram"]}
    assert (4, 3) in used  # lvl5 blocks at level 4: the sub-level rule
    src = bary.from_bytes(data)
    dec = dmm.decompress_bary(out)
    ref_values = src.values.astype(np.int64)
    got = bary.from_bytes(dec).values.astype(np.int64)
    mse = float(((got - ref_values) ** 2).mean())
    psnr = 10 * np.log10(2048**2 / mse) if mse else float("inf")
    assert abs(psnr - stats["psnr"]) < 1e-6
    assert int(np.abs(got - ref_values).max()) == stats["max_error"]
