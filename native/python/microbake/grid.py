"""The micromesh grid: micro-vertex and micro-triangle indices in u-major and bird-curve order.

A base triangle with corners W, U, V is split into ``4**level`` micro-triangles; a micro-vertex
has integer coordinates ``(u, v)`` with ``u + v <= 2**level``. Normative description:
``shared/spec/bird-curve.md``. Every single query is constant time (bit operations in the
native core); the ``*_table`` functions fill a whole level at once as numpy arrays.

Triangles are returned as ``(wu, wv, uu, uv, vu, vv, flipped)``: the corners W, U, V in the
curve's relabelled order and whether the winding is flipped against the base triangle. Grid
cells are ``(u, v, upper)``: the lower cell ``(u,v),(u+1,v),(u,v+1)`` or the upper one.
"""

from __future__ import annotations

import enum

import numpy as np
import numpy.typing as npt

from microbake import _native

__all__ = [
    "MAX_LEVEL",
    "VertexType",
    "bird_triangle",
    "bird_triangle_at",
    "bird_triangle_cell",
    "bird_triangle_index",
    "bird_triangles_table",
    "bird_vertex",
    "bird_vertex_index",
    "bird_vertices_table",
    "block_splits",
    "triangle_count",
    "umajor_to_bird_table",
    "umajor_triangle",
    "umajor_triangle_cell",
    "umajor_triangle_index",
    "umajor_triangles_table",
    "umajor_vertex",
    "umajor_vertex_index",
    "vertex_count",
    "vertex_level",
    "vertex_type",
]

MAX_LEVEL: int = _native.MAX_BARY_LEVEL
"""Highest subdivision level the ``.bary`` container allows (15)."""

Triangle = tuple[int, int, int, int, int, int, int]
Cell = tuple[int, int, int]


class VertexType(enum.IntEnum):
    """DispC1 vertex type in the frame of the (sub)triangle being coded."""

    INTERIOR = 0
    EDGE0 = 1
    EDGE1 = 2
    EDGE2 = 3
    CORNER = 4


def vertex_count(level: int) -> int:
    """Micro-vertices at ``level``: ``(N+1)(N+2)/2`` with ``N = 2**level``."""
    return _native.vertex_count(level)


def triangle_count(level: int) -> int:
    """Micro-triangles at ``level``: ``4**level``."""
    return _native.triangle_count(level)


def umajor_vertex_index(u: int, v: int, level: int) -> int:
    return _native.umajor_vertex_index(u, v, level)


def umajor_vertex(index: int, level: int) -> tuple[int, int]:
    return _native.umajor_vertex(index, level)


def bird_vertex_index(u: int, v: int, level: int) -> int:
    return _native.bird_vertex_index(u, v, level)


def bird_vertex(index: int, level: int) -> tuple[int, int]:
    return _native.bird_vertex(index, level)


def umajor_triangle_index(u: int, v: int, upper: int, level: int) -> int:
    return _native.umajor_triangle_index(u, v, upper, level)


def umajor_triangle_cell(index: int, level: int) -> Cell:
    return _native.umajor_triangle_cell(index, level)


def umajor_triangle(index: int, level: int) -> Triangle:
    return _native.umajor_triangle(index, level)


def bird_triangle_index(u: int, v: int, upper: int, level: int) -> int:
    return _native.bird_triangle_index(u, v, upper, level)


def bird_triangle_cell(index: int, level: int) -> Cell:
    return _native.bird_triangle_cell(index, level)


def bird_triangle(index: int, level: int) -> Triangle:
    return _native.bird_triangle(index, level)


def bird_triangle_at(u: float, v: float, level: int) -> int:
    """Bird index of the micro-triangle holding barycentric point ``(u, v)`` (clamped onto the
    triangle; points on an edge go to the cell with the larger lattice coordinates)."""
    return _native.bird_triangle_at(u, v, level)


def vertex_level(u: int, v: int, level: int) -> int:
    return _native.vertex_level(u, v, level)


def vertex_type(u: int, v: int, level: int) -> VertexType:
    return VertexType(_native.vertex_type(u, v, level))


def umajor_to_bird_table(level: int) -> npt.NDArray[np.uint32]:
    """``table[i]`` = bird index of u-major vertex ``i`` (levels 0..12)."""
    return _native.umajor_to_bird_vertices(level)


def bird_vertices_table(level: int) -> npt.NDArray[np.uint32]:
    """``(vertex_count, 2)`` array: ``(u, v)`` of each bird-order vertex (levels 0..12)."""
    return _native.bird_vertices(level)


def bird_triangles_table(level: int) -> npt.NDArray[np.uint32]:
    """``(4**level, 7)`` array of bird-order triangles (levels 0..12)."""
    return _native.bird_triangles(level)


def umajor_triangles_table(level: int) -> npt.NDArray[np.uint32]:
    """``(4**level, 7)`` array of u-major triangles (levels 0..12)."""
    return _native.umajor_triangles(level)


def block_splits(base_level: int, block_level: int) -> npt.NDArray[np.uint32]:
    """How a level-``base_level`` triangle splits into blocks of level ``block_level`` (DispC1).

    One row per block, in block order: ``wu, wv, uu, uv, vu, vv, flipped, sign_bits,
    base_edge_indices`` (the block's corners; ``sign_bits`` bit 0 = U - W
    points to +u, bit 1 = V - W points to +v; ``base_edge_indices`` holds 2 bits per block
    edge W-U, U-V, V-W: the base edge it lies on, or 3). Coordinates are at level
    ``max(base_level, block_level)``."""
    return _native.block_splits(base_level, block_level)
