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

}  // namespace

void decode_block(BlockFormat f, const uint8_t* block, uint16_t* out) {
  const FormatCode& fc = detail::format_code(f);
  BitReader r;
  std::memcpy(r.buf, block, fc.bytes);
  std::memset(r.buf + fc.bytes, 0, sizeof(r.buf) - fc.bytes);
  if (f == BlockFormat::Lvl3Pack512) {
    for (uint32_t i = 0; i < fc.count; ++i) out[i] = uint16_t(r.get(11 * i, 11));
    return;
  }
  uint32_t shift[6][4] = {};
  for (uint32_t l = 0; l <= fc.level; ++l)
    if (fc.shift_width[l])
      for (uint32_t t = 0; t < 4; ++t) shift[l][t] = r.get(fc.shift_bit[l][t], fc.shift_width[l]);
  for (uint32_t i = 0; i < 3; ++i) out[i] = uint16_t(r.get(11 * i, 11));
  for (uint32_t i = 3; i < fc.count; ++i) {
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
    decode_block(f, data, block);
    std::memcpy(bird, block, count * sizeof(uint16_t));  // the level-L values are a prefix
  } else {
    const detail::SplitMap& m = *detail::split_map(level, fl);
    const uint32_t bytes = block_bytes(f);
    for (uint32_t k = 0; k < m.blocks; ++k) {
      decode_block(f, data + size_t(k) * bytes, block);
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
