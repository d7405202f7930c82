// microbake/bird_curve.h - the micromesh grid: u-major and bird-curve orders.
//
// A base triangle with corners W, U, V (its vertices 0, 1, 2) is split 4^L times. At level
// L there are N = 2^L segments per edge; a micro-vertex has integer coordinates (u, v) with
// u, v >= 0, u + v <= N and w = N - u - v. See ../shared/spec/bird-curve.md (normative).
//
// Every single query below is constant time: a fixed number of bit operations that does not
// depend on the level (the bulk functions are loops over them). Levels are 0..15, the range
// the .bary container allows; functions do not check their arguments beyond what is stated
// (callers validate at the boundary), and none of them allocates or touches global state.
#pragma once

#include <bit>
#include <cstddef>
#include <cstdint>

namespace microbake {

inline constexpr uint32_t kMaxBaryLevel = 15;

// (N + 1)(N + 2) / 2 micro-vertices at level L: 3, 6, 15, 45, 153, 561, ...
constexpr uint32_t vertex_count(uint32_t level) {
  const uint32_t n = 1u << level;
  return (n + 1) * (n + 2) / 2;
}
// 4^L micro-triangles at level L.
constexpr uint32_t triangle_count(uint32_t level) {
  return 1u << (2 * level);
}

struct MicroVertex {
  uint32_t u;
  uint32_t v;
};

// The three corners (w, u, v) of a micro-triangle in the relabelled order of the bird curve
// (for u-major: W, U, V of the grid triangle as listed in bird-curve.md), and whether its
// winding is flipped against the base triangle.
struct MicroTriangle {
  MicroVertex w;
  MicroVertex u;
  MicroVertex v;
  uint32_t flipped;
};

// A grid cell: the lower triangle (u,v),(u+1,v),(u,v+1) or, with upper = 1, the upper one
// (u+1,v+1),(u,v+1),(u+1,v). Valid cells: u + v <= N - 1 (lower), u + v <= N - 2 (upper).
struct GridCell {
  uint32_t u;
  uint32_t v;
  uint32_t upper;
};

// ---- u-major layout (ValueLayout 1) ------------------------------------------------------
constexpr uint32_t umajor_vertex_index(uint32_t u, uint32_t v, uint32_t level);
MicroVertex umajor_vertex(uint32_t index, uint32_t level);
constexpr uint32_t umajor_triangle_index(GridCell cell, uint32_t level);
GridCell umajor_triangle_cell(uint32_t index, uint32_t level);
MicroTriangle umajor_triangle(uint32_t index, uint32_t level);

// ---- bird curve (ValueLayout 2) ----------------------------------------------------------
// Micro-vertex bird index <-> coordinates. Level-major: the first vertex_count(l) indices of
// a level-L array are the whole level-l array.
constexpr uint32_t bird_vertex_index(uint32_t u, uint32_t v, uint32_t level);
MicroVertex bird_vertex(uint32_t index, uint32_t level);

// Micro-triangle bird index <-> grid cell and corners.
constexpr uint32_t bird_triangle_index(GridCell cell, uint32_t level);
constexpr GridCell bird_triangle_cell(uint32_t index, uint32_t level);
MicroTriangle bird_triangle(uint32_t index, uint32_t level);

// The micro-triangle (bird index) that contains barycentric point (u, v) of the base
// triangle (u weights U, v weights V). Points outside are clamped onto the triangle; points
// on a shared edge go to the cell with the larger lattice coordinates (floor rule).
// NaN maps to triangle 0. grid_cell_at is the same point's cell (inline, for loops that
// look cells up in tables of their own).
uint32_t bird_triangle_at(float u, float v, uint32_t level);
inline GridCell grid_cell_at(float u, float v, uint32_t level);

// ---- vertex level and type (used by the DispC1 codec) ------------------------------------
// Level of a micro-vertex: 0 for the corners, else L - trailing_zeros(u | v | w).
constexpr uint32_t vertex_level(uint32_t u, uint32_t v, uint32_t level);

enum class VertexType : uint32_t { Interior = 0, Edge0 = 1, Edge1 = 2, Edge2 = 3, Corner = 4 };
// Type in the frame of the (sub)triangle whose level is `level`: w = 0 -> Edge1, else u = 0
// -> Edge2, else v = 0 -> Edge0, else Interior; the three corners -> Corner.
constexpr VertexType vertex_type(uint32_t u, uint32_t v, uint32_t level);

// ---- block splits ----------------------------------------------------------------------
// A base triangle of level L coded in blocks of level F < L is split L - F times with the
// bird rule: block k is bird micro-triangle k at level L - F, its corners scaled by 2^F.
struct BlockSplit {
  MicroTriangle corners;       // in level max(L, F) coordinates
  uint32_t sign_bits;          // bit 0: (U - W).u > 0, bit 1: (V - W).v > 0
  uint32_t base_edge_indices;  // 2 bits per block edge (W-U, U-V, V-W): base edge 0..2, or 3 if interior
};
// Block k (0 <= k < 4^(base_level - block_level)); for base_level <= block_level the single
// block is the whole triangle, in block-level coordinates.
BlockSplit block_split(uint32_t k, uint32_t base_level, uint32_t block_level);

// ---- bulk versions ------------------------------------------------------------------------
// Each fills a whole level. Buffers are caller-owned and must hold the stated element count.
// out_bird[i] = bird index of the u-major vertex i; vertex_count(level) entries.
void fill_umajor_to_bird_vertices(uint32_t level, uint32_t* out_bird);
// out_uv[2i], out_uv[2i+1] = (u, v) of bird vertex i; 2 * vertex_count(level) entries.
void fill_bird_vertices(uint32_t level, uint32_t* out_uv);
// out[7k .. 7k+6] = wu, wv, uu, uv, vu, vv, flipped of bird micro-triangle k;
// 7 * triangle_count(level) entries.
void fill_bird_triangles(uint32_t level, uint32_t* out);
// The same for u-major micro-triangles.
void fill_umajor_triangles(uint32_t level, uint32_t* out);

// ---- inline definitions (constexpr: the DispC1 codec builds its tables at compile time) ---
namespace detail {

// Bits r of the result: XOR of bits r+1 .. 15 of x ("parity strictly above r").
constexpr uint32_t parity_above(uint32_t x) {
  uint32_t y = x & 0xFFFFu;
  y ^= y >> 1;
  y ^= y >> 2;
  y ^= y >> 4;
  y ^= y >> 8;
  return y >> 1;
}

// Even bits of x (bits 0, 2, 4, ...) compacted into bits 0, 1, 2, ...
constexpr uint32_t compact_even_bits(uint32_t x) {
  x &= 0x55555555u;
  x = (x | (x >> 1)) & 0x33333333u;
  x = (x | (x >> 2)) & 0x0F0F0F0Fu;
  x = (x | (x >> 4)) & 0x00FF00FFu;
  x = (x | (x >> 8)) & 0x0000FFFFu;
  return x;
}

constexpr uint32_t spread_to_even_bits(uint32_t x) {
  x &= 0x0000FFFFu;
  x = (x | (x << 8)) & 0x00FF00FFu;
  x = (x | (x << 4)) & 0x0F0F0F0Fu;
  x = (x | (x << 2)) & 0x33333333u;
  x = (x | (x << 1)) & 0x55555555u;
  return x;
}

constexpr uint32_t low_mask(uint32_t level) {
  return (1u << level) - 1u;
}

// Rank of bird micro-triangle k among the lower cells that precede it at its level: the
// number of upper cells before k is (k + S) / 2, where S sums +-2^r over the digits r with
// an odd value (1 or 3), + when the digits above r hold an odd number of 1s.
constexpr uint32_t lower_rank(uint32_t k) {
  const uint32_t lo = compact_even_bits(k);
  const uint32_t hi = compact_even_bits(k >> 1);
  const uint32_t ones = lo & ~hi;
  const uint32_t odd_above = parity_above(ones);
  const int64_t s = int64_t(lo & odd_above) - int64_t(lo & ~odd_above);
  return uint32_t((int64_t(k) - s) / 2);
}

}  // namespace detail

constexpr uint32_t umajor_vertex_index(uint32_t u, uint32_t v, uint32_t level) {
  const uint32_t n = 1u << level;
  return u * (n + 2) - u * (u + 1) / 2 + v;
}

constexpr uint32_t umajor_triangle_index(GridCell cell, uint32_t level) {
  const uint32_t n = 1u << level;
  return cell.u * 2 * n - cell.u * cell.u + 2 * cell.v + cell.upper;
}

inline GridCell grid_cell_at(float u, float v, uint32_t level) {
  if (!(u >= 0.0f)) u = 0.0f;  // also catches NaN
  if (!(v >= 0.0f)) v = 0.0f;
  if (u + v > 1.0f) {
    const float s = u + v;
    u /= s;
    v /= s;
  }
  const uint32_t n = 1u << level;
  const float fu = u * float(n), fv = v * float(n);
  int64_t iu = int64_t(fu), iv = int64_t(fv);
  if (iu > int64_t(n) - 1) iu = int64_t(n) - 1;
  if (iv > int64_t(n) - 1 - iu) iv = int64_t(n) - 1 - iu;
  uint32_t upper = 0;
  if (iu + iv <= int64_t(n) - 2 && (fu - float(iu)) + (fv - float(iv)) > 1.0f) upper = 1;
  return {uint32_t(iu), uint32_t(iv), upper};
}

constexpr uint32_t bird_triangle_index(GridCell cell, uint32_t level) {
  const uint32_t m = detail::low_mask(level);
  const uint32_t n = 1u << level;
  const uint32_t iu = cell.u, iv = cell.v;
  const uint32_t iw = n - 1 - cell.upper - iu - iv;
  const uint32_t ones = ~(iu ^ iv) & ~(iu ^ iw) & m;  // all three bits equal -> middle child
  const uint32_t c = detail::parity_above(ones);      // complement state above each digit
  const uint32_t au = (iu ^ c) & m, av = (iv ^ c) & m, aw = (iw ^ c) & m;
  const uint32_t threes = av & ~ones;
  const uint32_t t = detail::parity_above(ones | threes);  // u/w swap state above each digit
  const uint32_t u_slot = (au & ~t) | (aw & t);
  const uint32_t twos = u_slot & ~ones & ~threes;
  const uint32_t lo = ones | threes;
  const uint32_t hi = twos | threes;
  return detail::spread_to_even_bits(lo) | (detail::spread_to_even_bits(hi) << 1);
}

constexpr GridCell bird_triangle_cell(uint32_t index, uint32_t level) {
  const uint32_t m = detail::low_mask(level);
  const uint32_t lo = detail::compact_even_bits(index) & m;
  const uint32_t hi = detail::compact_even_bits(index >> 1) & m;
  const uint32_t ones = lo & ~hi, threes = lo & hi, twos = hi & ~lo, zeros = ~hi & ~lo & m;
  const uint32_t c = detail::parity_above(ones) & m;
  const uint32_t t = detail::parity_above(lo) & m;
  const uint32_t iu = ((twos & ~t) | (zeros & t)) ^ c;
  const uint32_t iv = threes ^ c;
  return {iu & m, iv & m, uint32_t(std::popcount(ones) & 1)};
}

constexpr uint32_t bird_vertex_index(uint32_t u, uint32_t v, uint32_t level) {
  const uint32_t n = 1u << level;
  const uint32_t w = n - u - v;
  if (u == 0 && v == 0) return 0;
  if (u == n) return 1;
  if (v == n) return 2;
  const uint32_t t = uint32_t(std::countr_zero(u | v | w));
  const uint32_t vl = level - t;  // this vertex's level, >= 1
  const uint32_t ru = u >> t, rv = v >> t;
  const uint32_t slot = (ru & 1u) ? ((rv & 1u) ? 1u : 2u) : 0u;
  const uint32_t k = bird_triangle_index({ru >> 1, rv >> 1, 0}, vl - 1);
  return vertex_count(vl - 1) + 3 * detail::lower_rank(k) + slot;
}

constexpr uint32_t vertex_level(uint32_t u, uint32_t v, uint32_t level) {
  const uint32_t n = 1u << level;
  const uint32_t w = n - u - v;
  if ((u == n) || (v == n) || (w == n)) return 0;
  return level - uint32_t(std::countr_zero(u | v | w));
}

constexpr VertexType vertex_type(uint32_t u, uint32_t v, uint32_t level) {
  const uint32_t n = 1u << level;
  const uint32_t w = n - u - v;
  if (u == n || v == n || w == n) return VertexType::Corner;
  if (w == 0) return VertexType::Edge1;
  if (u == 0) return VertexType::Edge2;
  if (v == 0) return VertexType::Edge0;
  return VertexType::Interior;
}

}  // namespace microbake
