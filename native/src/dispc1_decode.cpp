// DispC1 decoder: bit-exact with NVIDIA's (prediction from the two parents, correction times
// 2^shift, wrap mod 2048; reserved bits ignored). Table-driven: one pass over the block's
// vertices in bird order, whose parents always come earlier.
#include <cstring>

#include "dispc1_tables.h"

namespace microbake::dispc1 {
namespace {

using detail::FormatCode;

struct BitReader {
  uint8_t buf[136];  // the block plus 8 zero bytes, so every field is one unaligned 64-bit load
  uint32_t get(uint32_t pos, uint32_t width) const {
    uint64_t x;
    std::memcpy(&x, buf + (pos >> 3), 8);
    return uint32_t(x >> (pos & 7)) & ((1u << width) - 1);
  }
};

// Bits decode_block(f, level) reads, one bit per stream bit.
struct ReadMask {
  uint8_t bits[128];
};
constexpr ReadMask make_mask(BlockFormat f, uint32_t level) {
  ReadMask m{};
  const FormatCode& fc = detail::format_code(f, level);
  auto mark = [&m](uint32_t pos, uint32_t width) {
    for (uint32_t b = pos; b < pos + width; ++b) m.bits[b >> 3] = uint8_t(m.bits[b >> 3] | (1u << (b & 7)));
  };
  const uint32_t count = vertex_count(level < fc.level ? level : fc.level);
  for (uint32_t i = 0; i < count; ++i) mark(fc.v[i].bit, fc.v[i].width);
  for (uint32_t l = 0; l <= fc.level && l <= level; ++l)
    if (fc.shift_width[l])
      for (uint32_t t = 0; t < 4; ++t) mark(fc.shift_bit[l][t], fc.shift_width[l]);
  return m;
}
// per format, levels 0..F
inline constexpr ReadMask kMaskLvl3[4] = {
    make_mask(BlockFormat::Lvl3Pack512, 0), make_mask(BlockFormat::Lvl3Pack512, 1),
    make_mask(BlockFormat::Lvl3Pack512, 2), make_mask(BlockFormat::Lvl3Pack512, 3)};
inline constexpr ReadMask kMaskLvl4[5] = {
    make_mask(BlockFormat::Lvl4Pack1024, 0), make_mask(BlockFormat::Lvl4Pack1024, 1),
    make_mask(BlockFormat::Lvl4Pack1024, 2), make_mask(BlockFormat::Lvl4Pack1024, 3),
    make_mask(BlockFormat::Lvl4Pack1024, 4)};
inline constexpr ReadMask kMaskLvl5[6] = {
    make_mask(BlockFormat::Lvl5Pack1024, 0), make_mask(BlockFormat::Lvl5Pack1024, 1),
    make_mask(BlockFormat::Lvl5Pack1024, 2), make_mask(BlockFormat::Lvl5Pack1024, 3),
    make_mask(BlockFormat::Lvl5Pack1024, 4), make_mask(BlockFormat::Lvl5Pack1024, 5)};

}  // namespace

uint32_t first_unread_bit(BlockFormat f, uint32_t level, const uint8_t* block) {
  const uint32_t fl = block_level(f);
  if (level > fl) level = fl;
  const ReadMask& m = f == BlockFormat::Lvl3Pack512    ? kMaskLvl3[level]
                      : f == BlockFormat::Lvl4Pack1024 ? kMaskLvl4[level]
                                                       : kMaskLvl5[level];
  for (uint32_t i = 0; i < block_bytes(f); ++i)
    if (const uint32_t extra = block[i] & ~m.bits[i]) return 8 * i + uint32_t(__builtin_ctz(extra));
  return UINT32_MAX;
}

void decode_block(BlockFormat f, uint32_t level, const uint8_t* block, uint16_t* out) {
  const FormatCode& fc = detail::format_code(f, level);  // below F: the sub-level rule's shifts
  const uint32_t count = vertex_count(level < fc.level ? level : fc.level);
  BitReader r;
  std::memcpy(r.buf, block, fc.bytes);
  std::memset(r.buf + fc.bytes, 0, sizeof(r.buf) - fc.bytes);
  if (f == BlockFormat::Lvl3Pack512) {
    for (uint32_t i = 0; i < count; ++i) out[i] = uint16_t(r.get(11 * i, 11));
    return;
  }
  uint32_t shift[6][4] = {};
  for (uint32_t l = 0; l <= fc.level; ++l)
    if (fc.shift_width[l])
      for (uint32_t t = 0; t < 4; ++t) shift[l][t] = r.get(fc.shift_bit[l][t], fc.shift_width[l]);
  for (uint32_t i = 0; i < 3; ++i) out[i] = uint16_t(r.get(11 * i, 11));
  for (uint32_t i = 3; i < count; ++i) {
    const detail::VertexCode& c = fc.v[i];
    const uint32_t sign = 1u << (c.width - 1);
    const uint32_t corr = (r.get(c.bit, c.width) ^ sign) - sign;  // two's complement, as uint32
    const uint32_t p = (uint32_t(out[c.a]) + out[c.b] + 1) >> 1;
    out[i] = uint16_t((p + (corr << shift[c.level][c.type])) & 2047u);
  }
}

void decode_triangle(BlockFormat f, uint32_t level, const uint8_t* data, Layout layout, uint16_t* values) {
  const uint32_t fl = block_level(f);
  const uint32_t count = vertex_count(level);
  uint16_t bird[detail::kMaxBlockValues];
  uint16_t block[detail::kMaxBlockValues];
  if (level <= fl) {
    decode_block(f, level, data, bird);  // the level-L values are a prefix of the block's slots
  } else {
    const detail::SplitMap& m = *detail::split_map(level, fl);
    const uint32_t bytes = block_bytes(f);
    for (uint32_t k = 0; k < m.blocks; ++k) {
      decode_block(f, fl, data + size_t(k) * bytes, block);
      for (uint32_t i = 0; i < m.per_block; ++i) bird[m.base[k][i]] = block[i];
    }
  }
  if (layout == Layout::BirdCurve) {
    std::memcpy(values, bird, count * sizeof(uint16_t));
  } else {
    const uint16_t* order = detail::kOrders[level].bird_of_umajor;
    for (uint32_t i = 0; i < count; ++i) values[i] = bird[order[i]];
  }
}

}  // namespace microbake::dispc1
