"""The bird curve and u-major layout against ../shared/vectors/layout/layouts.json."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from microbake import grid

BLOCK_LEVEL = {1: 3, 2: 4, 3: 5}  # DispC1 block format -> block level
BLOCK_BYTES = {1: 64, 2: 128, 3: 128}


@pytest.fixture(scope="module")
def layouts(vectors: Path) -> dict[str, Any]:
    return json.loads((vectors / "layout" / "layouts.json").read_text())


def test_every_level_is_covered(layouts: dict[str, Any]) -> None:
    assert [lv["level"] for lv in layouts["levels"]] == [0, 1, 2, 3, 4, 5]


@pytest.mark.parametrize("level", range(6))
def test_umajor_vertices(layouts: dict[str, Any], level: int) -> None:
    ref = layouts["levels"][level]["umajor_uv"]
    assert [list(grid.umajor_vertex(i, level)) for i in range(grid.vertex_count(level))] == ref
    assert [grid.umajor_vertex_index(u, v, level) for u, v in ref] == list(range(len(ref)))


@pytest.mark.parametrize("level", range(6))
def test_bird_vertices(layouts: dict[str, Any], level: int) -> None:
    entry = layouts["levels"][level]
    ref = entry["bird_vertex"]
    assert grid.umajor_to_bird_table(level).tolist() == ref
    assert [grid.bird_vertex_index(u, v, level) for u, v in entry["umajor_uv"]] == ref
    # and back: bird index -> (u, v)
    table = grid.bird_vertices_table(level)
    for (u, v), b in zip(entry["umajor_uv"], ref, strict=True):
        assert grid.bird_vertex(b, level) == (u, v)
        assert table[b].tolist() == [u, v]


@pytest.mark.parametrize("level", range(6))
def test_bird_triangles(layouts: dict[str, Any], level: int) -> None:
    ref = layouts["levels"][level]["bird_triangles"]
    assert grid.bird_triangles_table(level).tolist() == ref
    assert [list(grid.bird_triangle(k, level)) for k in range(len(ref))] == ref


def test_block_splits(layouts: dict[str, Any]) -> None:
    cases = layouts["block_triangles"]
    assert {(c["format"], c["base_level"]) for c in cases} == {(f, lv) for f in (1, 2, 3) for lv in range(8)}
    for case in cases:
        fmt, base = case["format"], case["base_level"]
        rows = grid.block_splits(base, BLOCK_LEVEL[fmt])
        assert len(rows) == len(case["blocks"]), (fmt, base)
        for k, (row, ref) in enumerate(zip(rows.tolist(), case["blocks"], strict=True)):
            expected = [
                *ref["w"],
                *ref["u"],
                *ref["v"],
                ref["flipped"],
                ref["signBits"],
                ref["baseEdgeIndices"],
            ]
            assert row == expected, (fmt, base, k)
            assert ref["byteOffset"] == k * BLOCK_BYTES[fmt]


def test_spec_examples() -> None:
    # bird-curve.md, level 2: u-major index -> (u,v) -> bird index
    expected = [0, 6, 3, 12, 2, 8, 7, 14, 13, 5, 9, 4, 11, 10, 1]
    assert grid.umajor_to_bird_table(2).tolist() == expected
    assert [grid.vertex_count(lv) for lv in range(6)] == [3, 6, 15, 45, 153, 561]
    assert grid.bird_triangle(1, 1) == (0, 1, 1, 1, 1, 0, 1)


def test_prefix_property_of_bird_vertices() -> None:
    # The first vertex_count(l) entries of a level-L array are the level-l array, scaled.
    big = grid.bird_vertices_table(8)
    for lv in range(8):
        small = grid.bird_vertices_table(lv)
        assert np.array_equal(big[: len(small)], small << (8 - lv))
