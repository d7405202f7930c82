// Bird-curve and u-major index arithmetic, with bit operations only.
//
// How the bird curve is inverted without recursion: track a micro-triangle by its integer
// lattice coordinates (iu, iv, iw) = the cell's minimum corner and iw = N-1-iu-iv (lower
// cell) or N-2-iu-iv (upper cell). Descending one level picks the child whose corner
// region holds the cell: child 0 when the top bit of w is set, 2 for u, 3 for v, and the
// middle child 1 when none is (at most one can be, since iu+iv+iw < N). Children 0, 2, 3
// keep the coordinates with that top bit dropped; child 3 also swaps the u and w labels,
// and child 1 swaps them and complements all three (x -> N/2-1-x). So bit r of the
// original coordinates, read through two parities of the digits above it - c (number of
// 1-digits, complement) and t (number of 1- and 3-digits, swap) - gives digit r directly.
// Both parities are prefix XORs, computed below in log2(16) steps for every digit at once.
#include "microbake/bird_curve.h"

#include <bit>
#include <cmath>
#include <initializer_list>

namespace microbake {
namespace {

// Inverse of lower_rank over lower cells at `level`: walks the digits from the top, one
// subtraction each (the only query here whose cost grows with the level, at most 15 steps).
inline uint32_t lower_with_rank(uint32_t rank, uint32_t level) {
  uint32_t k = 0;
  uint32_t upper = 0;
  uint64_t q = rank;
  for (uint32_t r = level; r-- > 0;) {
    const uint64_t quarter = uint64_t(1) << (2 * r);
    const uint64_t half_lowers = (quarter + (uint64_t(1) << r)) / 2;  // lowers below a lower node
    const uint64_t half_uppers = quarter - half_lowers;               // lowers below an upper node
    const uint64_t c0 = upper ? half_uppers : half_lowers;            // children 0, 2, 3 share the parent's kind
    const uint64_t c1 = upper ? half_lowers : half_uppers;            // child 1 is the other kind
    uint32_t d;
    if (q < c0) {
      d = 0;
    } else if (q < c0 + c1) {
      d = 1;
      q -= c0;
    } else if (q < 2 * c0 + c1) {
      d = 2;
      q -= c0 + c1;
    } else {
      d = 3;
      q -= 2 * c0 + c1;
    }
    upper ^= (d == 1);
    k = (k << 2) | d;
  }
  return k;
}

}  // namespace

MicroVertex umajor_vertex(uint32_t index, uint32_t level) {
  // Row u starts at u(N+2) - u(u+1)/2; solve the quadratic, then fix the rounding.
  const int64_t n = int64_t(1) << level;
  const double b = 2.0 * double(n) + 3.0;
  int64_t u = int64_t((b - std::sqrt(b * b - 8.0 * double(index))) / 2.0);
  auto row_start = [n](int64_t r) { return r * (n + 2) - r * (r + 1) / 2; };
  if (u < 0) u = 0;
  while (u > 0 && row_start(u) > int64_t(index)) --u;
  while (u < n && row_start(u + 1) <= int64_t(index)) ++u;
  return {uint32_t(u), uint32_t(int64_t(index) - row_start(u))};
}

GridCell umajor_triangle_cell(uint32_t index, uint32_t level) {
  // Row u holds 2(N-u)-1 triangles and starts at u(2N-u).
  const int64_t n = int64_t(1) << level;
  int64_t u = int64_t(double(n) - std::sqrt(double(n) * double(n) - double(index)));
  auto row_start = [n](int64_t r) { return r * (2 * n - r); };
  if (u < 0) u = 0;
  while (u > 0 && row_start(u) > int64_t(index)) --u;
  while (u < n && row_start(u + 1) <= int64_t(index)) ++u;
  const uint32_t rest = uint32_t(int64_t(index) - row_start(u));
  return {uint32_t(u), rest >> 1, rest & 1u};
}

static MicroTriangle cell_corners(GridCell c, uint32_t flipped, uint32_t eu_negative) {
  // The four orientations the bird curve produces (eU = U - W, eV = V - W):
  // (+, unflipped) (1,0),(0,1); (+, flipped) (1,0),(1,-1);
  // (-, flipped) (-1,0),(-1,1); (-, unflipped) (-1,0),(0,-1).
  MicroTriangle t{};
  t.flipped = flipped;
  int32_t wu, wv, eu, evu, evv;
  if (!eu_negative) {
    eu = 1;
    if (!flipped) {
      wu = int32_t(c.u), wv = int32_t(c.v), evu = 0, evv = 1;
    } else {
      wu = int32_t(c.u), wv = int32_t(c.v) + 1, evu = 1, evv = -1;
    }
  } else {
    eu = -1;
    if (flipped) {
      wu = int32_t(c.u) + 1, wv = int32_t(c.v), evu = -1, evv = 1;
    } else {
      wu = int32_t(c.u) + 1, wv = int32_t(c.v) + 1, evu = 0, evv = -1;
    }
  }
  t.w = {uint32_t(wu), uint32_t(wv)};
  t.u = {uint32_t(wu + eu), uint32_t(wv)};
  t.v = {uint32_t(wu + evu), uint32_t(wv + evv)};
  return t;
}

MicroTriangle umajor_triangle(uint32_t index, uint32_t level) {
  const GridCell c = umajor_triangle_cell(index, level);
  if (!c.upper) return cell_corners(c, 0, 0);
  // Upper cell in u-major: corners (u+1,v+1), (u,v+1), (u+1,v) as listed in bird-curve.md.
  MicroTriangle t{};
  t.w = {c.u + 1, c.v + 1};
  t.u = {c.u, c.v + 1};
  t.v = {c.u + 1, c.v};
  t.flipped = 0;
  return t;
}

MicroTriangle bird_triangle(uint32_t index, uint32_t level) {
  const GridCell c = bird_triangle_cell(index, level);
  const uint32_t lo = detail::compact_even_bits(index) & detail::low_mask(level);
  const uint32_t hi = detail::compact_even_bits(index >> 1) & detail::low_mask(level);
  const uint32_t flipped = uint32_t(std::popcount(lo) & 1);           // odd number of 1s and 3s
  const uint32_t eu_negative = uint32_t(std::popcount(lo & hi) & 1);  // odd number of 3s
  return cell_corners(c, flipped, eu_negative);
}

uint32_t bird_triangle_at(float u, float v, uint32_t level) {
  return bird_triangle_index(grid_cell_at(u, v, level), level);
}

MicroVertex bird_vertex(uint32_t index, uint32_t level) {
  const uint32_t n = 1u << level;
  if (index == 0) return {0, 0};
  if (index == 1) return {n, 0};
  if (index == 2) return {0, n};
  uint32_t vl = 1;
  for (uint32_t l = 1; l < kMaxBaryLevel; ++l) vl += index >= vertex_count(l);  // branch-free
  const uint32_t j = index - vertex_count(vl - 1);
  const uint32_t rank = j / 3, slot = j % 3;
  const GridCell c = bird_triangle_cell(lower_with_rank(rank, vl - 1), vl - 1);
  const uint32_t ru = 2 * c.u + (slot != 0), rv = 2 * c.v + (slot != 2);
  const uint32_t scale = level - vl;
  return {ru << scale, rv << scale};
}

BlockSplit block_split(uint32_t k, uint32_t base_level, uint32_t block_level) {
  const uint32_t depth = base_level > block_level ? base_level - block_level : 0;
  const uint32_t scale = block_level;
  const uint32_t n = 1u << (depth + block_level);
  MicroTriangle t = bird_triangle(k, depth);
  for (MicroVertex* p : {&t.w, &t.u, &t.v}) p->u <<= scale, p->v <<= scale;
  BlockSplit b{};
  b.corners = t;
  b.sign_bits = uint32_t(t.u.u > t.w.u) | (uint32_t(t.v.v > t.w.v) << 1);
  // Which base edge (v = 0, w = 0, u = 0) holds both ends of each block edge.
  const MicroVertex ends[3][2] = {{t.w, t.u}, {t.u, t.v}, {t.v, t.w}};
  for (uint32_t e = 0; e < 3; ++e) {
    const MicroVertex a = ends[e][0], c = ends[e][1];
    uint32_t base = 3;
    if (a.v == 0 && c.v == 0)
      base = 0;
    else if (a.u + a.v == n && c.u + c.v == n)
      base = 1;
    else if (a.u == 0 && c.u == 0)
      base = 2;
    b.base_edge_indices |= base << (2 * e);
  }
  return b;
}

void fill_umajor_to_bird_vertices(uint32_t level, uint32_t* out_bird) {
  const uint32_t n = 1u << level;
  uint32_t i = 0;
  for (uint32_t u = 0; u <= n; ++u)
    for (uint32_t v = 0; v + u <= n; ++v) out_bird[i++] = bird_vertex_index(u, v, level);
}

void fill_bird_vertices(uint32_t level, uint32_t* out_uv) {
  // The inverse of the u-major walk: no per-vertex rank search needed.
  const uint32_t n = 1u << level;
  for (uint32_t u = 0; u <= n; ++u)
    for (uint32_t v = 0; v + u <= n; ++v) {
      const uint32_t b = bird_vertex_index(u, v, level);
      out_uv[2 * b] = u;
      out_uv[2 * b + 1] = v;
    }
}

static void write_triangle(const MicroTriangle& t, uint32_t* out) {
  out[0] = t.w.u, out[1] = t.w.v, out[2] = t.u.u, out[3] = t.u.v;
  out[4] = t.v.u, out[5] = t.v.v, out[6] = t.flipped;
}

void fill_bird_triangles(uint32_t level, uint32_t* out) {
  const uint32_t count = triangle_count(level);
  for (uint32_t k = 0; k < count; ++k) write_triangle(bird_triangle(k, level), out + 7 * size_t(k));
}

void fill_umajor_triangles(uint32_t level, uint32_t* out) {
  const uint32_t count = triangle_count(level);
  for (uint32_t k = 0; k < count; ++k) write_triangle(umajor_triangle(k, level), out + 7 * size_t(k));
}

}  // namespace microbake
