// Compile-time tables of the DispC1 bit layout (../shared/spec/dispc1.md), shared by the
// decoder and the encoder. Internal to native/src.
#pragma once

#include <cstdint>

#include "microbake/bird_curve.h"
#include "microbake/dispc1.h"

namespace microbake::dispc1::detail {

inline constexpr uint32_t kMaxBlockValues = 561;  // vertex_count(5)

// One micro-vertex of a block, in the block's bird order.
struct VertexCode {
  uint16_t a, b;  // parent slots (the ends of the coarser edge it bisects)
  uint16_t bit;   // first bit of its correction field (lvl3: of its value)
  uint8_t width;  // correction width n_level
  uint8_t level;  // vertex level 0..F
  uint8_t type;   // 0 interior, 1 edge0, 2 edge1, 3 edge2 (corners: 0, unused)
  uint8_t edge;   // 1 on the block's boundary (corners included)
  uint8_t u, v;   // block-local coordinates
};

struct FormatCode {
  uint32_t level;  // block level F
  uint32_t bytes;
  uint32_t count;  // vertex_count(F)
  uint8_t width[6];
  uint16_t start[6];
  uint8_t shift_width[6];    // 0: the level has no shift fields
  uint16_t shift_bit[6][4];  // absolute positions, order interior, edge0, edge1, edge2
  VertexCode v[kMaxBlockValues];
  uint16_t type_mask[4][kMaxBlockValues];  // 0xFFFF where vertex i has type t: lets loops pick a shift without a gather
  uint16_t edge_count[6][4];               // per level, vertices of each edge type (1..3)
  uint16_t edge_slot[6][4][32];            // and their slots
};

constexpr uint8_t block_vertex_type(uint32_t u, uint32_t v, uint32_t n) {
  const uint32_t w = n - u - v;
  if (w == 0) return 2;
  if (u == 0) return 3;
  if (v == 0) return 1;
  return 0;
}

// `sub_level` < F: the table of a sub-level block (dispc1.md, "Sub-level blocks"): the same
// corrections, with the shift fields NVIDIA's decoder reads for a triangle of that level (lvl4's
// for level 4, none below); every other shift is 0.
constexpr FormatCode make_format(uint32_t format, uint32_t sub_level = 5) {
  FormatCode fc{};
  const uint32_t f = format + 2, n = 1u << f;
  fc.level = f;
  fc.bytes = format == 1 ? 64 : 128;
  fc.count = vertex_count(f);
  constexpr uint8_t kWidth[3][6] = {{11, 11, 11, 11, 0, 0}, {11, 11, 11, 10, 5, 0}, {11, 11, 8, 4, 2, 1}};
  constexpr uint16_t kStart[3][6] = {{0, 33, 66, 165, 0, 0}, {0, 33, 66, 165, 465, 0}, {0, 33, 66, 138, 258, 474}};
  // (format, level) -> width and bit offsets relative to S = 8 * bytes - 64
  constexpr uint8_t kShiftWidth[3][6] = {{0, 0, 0, 0, 0, 0}, {0, 0, 0, 1, 3, 0}, {0, 0, 2, 3, 4, 4}};
  constexpr uint16_t kShiftBit[3][6][4] = {
      {},
      {{}, {}, {}, {58, 59, 60, 61}, {46, 49, 52, 55}, {}},
      {{}, {}, {54, 56, 58, 60}, {42, 45, 48, 51}, {26, 30, 34, 38}, {10, 14, 18, 22}},
  };
  const uint32_t s = 8 * fc.bytes - 64;
  // shifts by the triangle's level: its own format's below F only at level 4 (lvl4's fields)
  const uint32_t shifts_of = sub_level >= f ? format : sub_level == 4 ? 2 : 0;
  for (uint32_t l = 0; l < 6; ++l) {
    fc.width[l] = kWidth[format - 1][l];
    fc.start[l] = kStart[format - 1][l];
    fc.shift_width[l] = shifts_of ? kShiftWidth[shifts_of - 1][l] : 0;
    for (uint32_t t = 0; t < 4; ++t)
      fc.shift_bit[l][t] = uint16_t(fc.shift_width[l] ? s + kShiftBit[shifts_of - 1][l][t] : 0);
  }
  for (uint32_t u = 0; u <= n; ++u)
    for (uint32_t v = 0; u + v <= n; ++v) {
      const uint32_t i = bird_vertex_index(u, v, f);
      VertexCode& c = fc.v[i];
      c.u = uint8_t(u), c.v = uint8_t(v);
      c.level = uint8_t(vertex_level(u, v, f));
      c.type = block_vertex_type(u, v, n);
      fc.type_mask[c.type][i] = 0xFFFF;
      c.edge = uint8_t(u == 0 || v == 0 || u + v == n);
      if (i < 3) {
        c.bit = uint16_t(11 * i), c.width = 11;
        continue;
      }
      const uint32_t l = c.level, h = n >> l;
      uint32_t au = u, av = v, bu = u, bv = v;
      if ((u / h) % 2 == 0) {  // u/h even, v/h odd: along v
        av = v - h, bv = v + h;
      } else if ((v / h) % 2 == 0) {  // u/h odd, v/h even: along u
        au = u - h, bu = u + h;
      } else {  // both odd: along the w = const diagonal
        au = u + h, av = v - h, bu = u - h, bv = v + h;
      }
      c.a = uint16_t(bird_vertex_index(au, av, f));
      c.b = uint16_t(bird_vertex_index(bu, bv, f));
      if (format == 1) {
        c.bit = uint16_t(11 * i), c.width = 11;
      } else {
        c.width = fc.width[l];
        c.bit = uint16_t(fc.start[l] + (i - vertex_count(l - 1)) * c.width);
      }
    }
  for (uint32_t i = 3; i < fc.count; ++i) {
    const VertexCode& c = fc.v[i];
    if (c.type != 0) fc.edge_slot[c.level][c.type][fc.edge_count[c.level][c.type]++] = uint16_t(i);
  }
  return fc;
}

inline constexpr FormatCode kFormats[3] = {make_format(1), make_format(2), make_format(3)};

// Sub-level tables: lvl4 at levels 0..3, lvl5 at level 4, lvl5 at levels 0..3.
inline constexpr FormatCode kSubFormats[3] = {make_format(2, 3), make_format(3, 4), make_format(3, 3)};

constexpr const FormatCode& format_code(BlockFormat f) {
  return kFormats[uint32_t(f) - 1];
}

// The table a block of format f decodes by in a triangle of `level` (level < F: sub-level).
constexpr const FormatCode& format_code(BlockFormat f, uint32_t level) {
  if (f == BlockFormat::Lvl3Pack512 || level >= block_level(f)) return kFormats[uint32_t(f) - 1];
  if (f == BlockFormat::Lvl4Pack1024) return kSubFormats[0];
  return level == 4 ? kSubFormats[1] : kSubFormats[2];
}

// bird index of each u-major vertex, per level 0..5
struct LevelOrder {
  uint16_t bird_of_umajor[kMaxBlockValues];
};
constexpr LevelOrder make_order(uint32_t level) {
  LevelOrder o{};
  const uint32_t n = 1u << level;
  uint32_t i = 0;
  for (uint32_t u = 0; u <= n; ++u)
    for (uint32_t v = 0; u + v <= n; ++v) o.bird_of_umajor[i++] = uint16_t(bird_vertex_index(u, v, level));
  return o;
}
inline constexpr LevelOrder kOrders[6] = {make_order(0), make_order(1), make_order(2),
                                          make_order(3), make_order(4), make_order(5)};

// Per level 0..5: the bird indices of each edge's N+1 vertices from its first corner (edge 0
// W->U, 1 U->V, 2 V->W), and which bird slots lie on the triangle's boundary.
struct LevelEdges {
  uint16_t vertex[3][33];
  uint8_t on_edge[kMaxBlockValues];
};
constexpr LevelEdges make_edges(uint32_t level) {
  LevelEdges e{};
  const uint32_t n = 1u << level;
  for (uint32_t i = 0; i <= n; ++i) {
    e.vertex[0][i] = uint16_t(bird_vertex_index(i, 0, level));
    e.vertex[1][i] = uint16_t(bird_vertex_index(n - i, i, level));
    e.vertex[2][i] = uint16_t(bird_vertex_index(0, n - i, level));
  }
  for (uint32_t k = 0; k < 3; ++k)
    for (uint32_t i = 0; i <= n; ++i) e.on_edge[e.vertex[k][i]] = 1;
  return e;
}
inline constexpr LevelEdges kEdges[6] = {make_edges(0), make_edges(1), make_edges(2),
                                         make_edges(3), make_edges(4), make_edges(5)};

// For a base level L above the block level F: base bird index of local slot i of block k.
struct SplitMap {
  uint32_t blocks;
  uint32_t per_block;
  uint16_t base[16][kMaxBlockValues / 3 + 1];  // sized for 16 blocks x 45 or 4 x 153
};

constexpr SplitMap make_split(uint32_t base_level, uint32_t block_lvl) {
  SplitMap m{};
  const uint32_t depth = base_level - block_lvl;
  m.blocks = 1u << (2 * depth);
  m.per_block = vertex_count(block_lvl);
  const uint32_t nb = 1u << block_lvl;
  for (uint32_t k = 0; k < m.blocks; ++k) {
    // corners of bird sub-triangle k at `depth`, by the recursive definition, in level-L units
    int32_t wu = 0, wv = 0, uu = int32_t(1u << base_level), uv = 0, vu = 0, vv = int32_t(1u << base_level);
    for (uint32_t d = 0; d < depth; ++d) {
      const uint32_t digit = (k >> (2 * (depth - 1 - d))) & 3;
      const int32_t uwu = (uu + wu) / 2, uwv = (uv + wv) / 2, uvu = (uu + vu) / 2, uvv = (uv + vv) / 2;
      const int32_t vwu = (vu + wu) / 2, vwv = (vv + wv) / 2;
      if (digit == 0) {
        uu = uwu, uv = uwv, vu = vwu, vv = vwv;
      } else if (digit == 1) {
        wu = vwu, wv = vwv, vu = uwu, vv = uwv, uu = uvu, uv = uvv;
      } else if (digit == 2) {
        wu = uwu, wv = uwv, vu = uvu, vv = uvv;
      } else {
        wu = uvu, wv = uvv, uu = vwu, uv = vwv;
      }
    }
    const auto& fc = kFormats[block_lvl - 3];
    for (uint32_t i = 0; i < m.per_block; ++i) {
      const int32_t lu = fc.v[i].u, lv = fc.v[i].v;
      const int32_t bu = wu + (lu * (uu - wu) + lv * (vu - wu)) / int32_t(nb);
      const int32_t bv = wv + (lu * (uv - wv) + lv * (vv - wv)) / int32_t(nb);
      m.base[k][i] = uint16_t(bird_vertex_index(uint32_t(bu), uint32_t(bv), base_level));
    }
  }
  return m;
}

inline constexpr SplitMap kSplit43 = make_split(4, 3);
inline constexpr SplitMap kSplit53 = make_split(5, 3);
inline constexpr SplitMap kSplit54 = make_split(5, 4);

constexpr const SplitMap* split_map(uint32_t base_level, uint32_t block_lvl) {
  if (base_level == 4 && block_lvl == 3) return &kSplit43;
  if (base_level == 5 && block_lvl == 3) return &kSplit53;
  if (base_level == 5 && block_lvl == 4) return &kSplit54;
  return nullptr;
}

// The triangle encoder with an early exit, for the mesh compressor: bird order in and out;
// gives up (*aborted) as soon as a block's squared error passes block_budget.
// *reference (optional) tells what is known of the reference rule's encoding: the same as what
// was written (same), past the budget (over), or only its decoded values (done: in decoded).
struct ReferenceResult {
  uint16_t* decoded;  // room for vertex_count(level) values, or nullptr
  bool same, over, done;
  uint64_t sse;  // done: the reference's squared error
};
uint64_t encode_bird_triangle(BlockFormat f, uint32_t level, const uint16_t* bird, Strategy strategy,
                              uint64_t block_budget, uint8_t* data, uint16_t* decoded, bool* aborted,
                              ReferenceResult* reference = nullptr);

}  // namespace microbake::dispc1::detail
