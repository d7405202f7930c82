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

// Bits r of the result: XOR of bits r+1 .. 15 of x ("parity strictly above r").
inline uint32_t parity_above(uint32_t x) {
  uint32_t y = x & 0xFFFFu;
  y ^= y >> 1;
  y ^= y >> 2;
  y ^= y >> 4;
  y ^= y >> 8;
  return y >> 1;
}

// Even bits of x (bits 0, 2, 4, ...) compacted into bits 0, 1, 2, ...
inline uint32_t compact_even_bits(uint32_t x) {
  x &= 0x55555555u;
  x = (x | (x >> 1)) & 0x33333333u;
  x = (x | (x >> 2)) & 0x0F0F0F0Fu;
  x = (x | (x >> 4)) & 0x00FF00FFu;
  x = (x | (x >> 8)) & 0x0000FFFFu;
  return x;
}

inline uint32_t spread_to_even_bits(uint32_t x) {
  x &= 0x0000FFFFu;
  x = (x | (x << 8)) & 0x00FF00FFu;
  x = (x | (x << 4)) & 0x0F0F0F0Fu;
  x = (x | (x << 2)) & 0x33333333u;
  x = (x | (x << 1)) & 0x55555555u;
  return x;
}

inline uint32_t low_mask(uint32_t level) {
  return (1u << level) - 1u;
}

// Rank of bird micro-triangle k among the lower cells that precede it at its level: the
// number of upper cells before k is (k + S) / 2, where S sums +-2^r over the digits r with
// an odd value (1 or 3), + when the digits above r hold an odd number of 1s.
inline uint32_t lower_rank(uint32_t k) {
  const uint32_t lo = compact_even_bits(k);
  const uint32_t hi = compact_even_bits(k >> 1);
  const uint32_t ones = lo & ~hi;
  const uint32_t odd_above = parity_above(ones);
  const int64_t s = int64_t(lo & odd_above) - int64_t(lo & ~odd_above);
  return uint32_t((int64_t(k) - s) / 2);
}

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

uint32_t umajor_vertex_index(uint32_t u, uint32_t v, uint32_t level) {
  const uint32_t n = 1u << level;
  return u * (n + 2) - u * (u + 1) / 2 + v;
}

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

uint32_t umajor_triangle_index(GridCell cell, uint32_t level) {
  const uint32_t n = 1u << level;
  return cell.u * 2 * n - cell.u * cell.u + 2 * cell.v + cell.upper;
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

uint32_t bird_triangle_index(GridCell cell, uint32_t level) {
  const uint32_t m = low_mask(level);
  const uint32_t n = 1u << level;
  const uint32_t iu = cell.u, iv = cell.v;
  const uint32_t iw = n - 1 - cell.upper - iu - iv;
  const uint32_t ones = ~(iu ^ iv) & ~(iu ^ iw) & m;  // all three bits equal -> middle child
  const uint32_t c = parity_above(ones);              // complement state above each digit
  const uint32_t au = (iu ^ c) & m, av = (iv ^ c) & m, aw = (iw ^ c) & m;
  const uint32_t threes = av & ~ones;
  const uint32_t t = parity_above(ones | threes);  // u/w swap state above each digit
  const uint32_t u_slot = (au & ~t) | (aw & t);
  const uint32_t twos = u_slot & ~ones & ~threes;
  const uint32_t lo = ones | threes;
  const uint32_t hi = twos | threes;
  return spread_to_even_bits(lo) | (spread_to_even_bits(hi) << 1);
}

GridCell bird_triangle_cell(uint32_t index, uint32_t level) {
  const uint32_t m = low_mask(level);
  const uint32_t lo = compact_even_bits(index) & m;
  const uint32_t hi = compact_even_bits(index >> 1) & m;
  const uint32_t ones = lo & ~hi, threes = lo & hi, twos = hi & ~lo, zeros = ~hi & ~lo & m;
  const uint32_t c = parity_above(ones) & m;
  const uint32_t t = parity_above(lo) & m;
  const uint32_t iu = ((twos & ~t) | (zeros & t)) ^ c;
  const uint32_t iv = threes ^ c;
  return {iu & m, iv & m, uint32_t(std::popcount(ones) & 1)};
}

MicroTriangle bird_triangle(uint32_t index, uint32_t level) {
  const GridCell c = bird_triangle_cell(index, level);
  const uint32_t lo = compact_even_bits(index) & low_mask(level);
  const uint32_t hi = compact_even_bits(index >> 1) & low_mask(level);
  const uint32_t flipped = uint32_t(std::popcount(lo) & 1);           // odd number of 1s and 3s
  const uint32_t eu_negative = uint32_t(std::popcount(lo & hi) & 1);  // odd number of 3s
  return cell_corners(c, flipped, eu_negative);
}

uint32_t bird_triangle_at(float u, float v, uint32_t level) {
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
  return bird_triangle_index({uint32_t(iu), uint32_t(iv), upper}, level);
}

uint32_t bird_vertex_index(uint32_t u, uint32_t v, uint32_t level) {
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
  return vertex_count(vl - 1) + 3 * lower_rank(k) + slot;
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

uint32_t vertex_level(uint32_t u, uint32_t v, uint32_t level) {
  const uint32_t n = 1u << level;
  const uint32_t w = n - u - v;
  if ((u == n) || (v == n) || (w == n)) return 0;
  return level - uint32_t(std::countr_zero(u | v | w));
}

VertexType vertex_type(uint32_t u, uint32_t v, uint32_t level) {
  const uint32_t n = 1u << level;
  const uint32_t w = n - u - v;
  if (u == n || v == n || w == n) return VertexType::Corner;
  if (w == 0) return VertexType::Edge1;
  if (u == 0) return VertexType::Edge2;
  if (v == 0) return VertexType::Edge0;
  return VertexType::Interior;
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
