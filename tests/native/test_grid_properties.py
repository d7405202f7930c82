"""Property tests of the bird curve against the recursive definition in bird-curve.md."""

from __future__ import annotations

import functools

from hypothesis import given, settings
from hypothesis import strategies as st

from microbake import grid

Corner = tuple[int, int]


def reference_triangle(index: int, level: int) -> tuple[int, ...]:
    """bird-curve.md, applied literally: split depth first, relabel the children's corners."""
    n = 1 << level
    w: Corner = (0, 0)
    u: Corner = (n, 0)
    v: Corner = (0, n)
    flipped = 0
    for depth in range(level):
        digit = (index >> (2 * (level - 1 - depth))) & 3

        def mid(a: Corner, b: Corner) -> Corner:
            return ((a[0] + b[0]) // 2, (a[1] + b[1]) // 2)

        uw, uv, vw = mid(u, w), mid(u, v), mid(v, w)
        w, u, v = [(w, uw, vw), (vw, uv, uw), (uw, u, uv), (uv, vw, v)][digit]
        flipped ^= digit in (1, 3)
    return (*w, *u, *v, flipped)


@functools.cache
def reference_vertex_order(level: int) -> tuple[Corner, ...]:
    """Level-major bird vertex order, built the way bird-curve.md describes it."""
    n = 1 << level
    order: list[Corner] = [(0, 0), (n, 0), (0, n)]
    for lv in range(1, level + 1):
        scale = 1 << (level - lv)
        for k in range(grid.triangle_count(lv - 1)):
            t = reference_triangle(k, lv - 1)
            us, vs = (t[0], t[2], t[4]), (t[1], t[3], t[5])
            a, b = min(us), min(vs)
            if (a, b) not in ((t[0], t[1]), (t[2], t[3]), (t[4], t[5])):
                continue  # an upper triangle: its minimum corner is not one of its vertices
            for p in ((2 * a, 2 * b + 1), (2 * a + 1, 2 * b + 1), (2 * a + 1, 2 * b)):
                order.append((p[0] * scale, p[1] * scale))
    return tuple(order)


levels = st.integers(min_value=0, max_value=12)


@st.composite
def triangle_indices(draw: st.DrawFn, max_level: int = 12) -> tuple[int, int]:
    level = draw(st.integers(0, max_level))
    return draw(st.integers(0, grid.triangle_count(level) - 1)), level


@st.composite
def vertices(draw: st.DrawFn, max_level: int = 15) -> tuple[int, int, int]:
    level = draw(st.integers(0, max_level))
    n = 1 << level
    u = draw(st.integers(0, n))
    return u, draw(st.integers(0, n - u)), level


@given(triangle_indices())
@settings(max_examples=3000)
def test_triangle_matches_recursive_definition(case: tuple[int, int]) -> None:
    k, level = case
    assert grid.bird_triangle(k, level) == reference_triangle(k, level)


@given(triangle_indices(max_level=15))
@settings(max_examples=3000)
def test_triangle_index_round_trip(case: tuple[int, int]) -> None:
    k, level = case
    cell = grid.bird_triangle_cell(k, level)
    assert grid.bird_triangle_index(*cell, level) == k
    uk = grid.umajor_triangle_index(*cell, level)
    assert grid.umajor_triangle_cell(uk, level) == cell


@given(triangle_indices())
@settings(max_examples=2000)
def test_point_to_triangle(case: tuple[int, int]) -> None:
    k, level = case
    t = reference_triangle(k, level)
    n = 1 << level
    cu, cv = (t[0] + t[2] + t[4]) / (3 * n), (t[1] + t[3] + t[5]) / (3 * n)
    assert grid.bird_triangle_at(cu, cv, level) == k


@given(st.floats(0, 1), st.floats(0, 1), levels)
def test_any_point_lands_in_a_triangle_that_contains_it(u: float, v: float, level: int) -> None:
    if u + v > 1:
        u, v = 1 - v, 1 - u
    n = 1 << level
    t = grid.bird_triangle(grid.bird_triangle_at(u, v, level), level)
    lo_u, lo_v = min(t[0], t[2], t[4]), min(t[1], t[3], t[5])
    eps = 1e-4
    assert lo_u - eps <= u * n <= lo_u + 1 + eps
    assert lo_v - eps <= v * n <= lo_v + 1 + eps


@given(vertices())
@settings(max_examples=3000)
def test_vertex_round_trip(case: tuple[int, int, int]) -> None:
    u, v, level = case
    b = grid.bird_vertex_index(u, v, level)
    assert 0 <= b < grid.vertex_count(level)
    assert grid.bird_vertex(b, level) == (u, v)
    assert grid.umajor_vertex(grid.umajor_vertex_index(u, v, level), level) == (u, v)


@given(vertices())
def test_vertex_index_depends_only_on_its_own_level(case: tuple[int, int, int]) -> None:
    u, v, level = case
    vl = grid.vertex_level(u, v, level)
    shift = level - vl
    if vl > 0:
        assert grid.vertex_count(vl - 1) <= grid.bird_vertex_index(u, v, level) < grid.vertex_count(vl)
    # The same vertex in its own level's grid has the same bird index.
    assert grid.bird_vertex_index(u >> shift, v >> shift, vl) == grid.bird_vertex_index(u, v, level)


def test_vertex_order_matches_definition_exhaustively() -> None:
    for level in range(8):
        order = reference_vertex_order(level)
        assert len(order) == grid.vertex_count(level)
        assert [tuple(p) for p in grid.bird_vertices_table(level).tolist()] == list(order)


@given(vertices())
def test_vertex_type(case: tuple[int, int, int]) -> None:
    u, v, level = case
    n = 1 << level
    w = n - u - v
    t = grid.vertex_type(u, v, level)
    if n in (u, v, w):
        assert t is grid.VertexType.CORNER
    elif w == 0:
        assert t is grid.VertexType.EDGE1
    elif u == 0:
        assert t is grid.VertexType.EDGE2
    elif v == 0:
        assert t is grid.VertexType.EDGE0
    else:
        assert t is grid.VertexType.INTERIOR


def test_invalid_arguments_raise() -> None:
    import pytest

    with pytest.raises(ValueError, match="level 16"):
        grid.vertex_count(16)
    with pytest.raises(ValueError, match="outside the triangle"):
        grid.bird_vertex_index(3, 2, 2)
    with pytest.raises(IndexError):
        grid.bird_triangle(16, 2)
    with pytest.raises(ValueError):
        grid.bird_triangle_index(0, 3, 1, 2)
