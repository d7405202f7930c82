// DispC1 encoder. Closed loop, level by level, on the decoded coarser values (the decoder's
// predictions). Strategy::Reference is NVIDIA's rule (dispc1.md, "Encoding"), proven byte for
// byte by the enc_*.bin vectors. Strategy::Optimized also tries, per level and vertex type,
// the three shifts below the reference one and keeps the least squared error; if that changes
// anything, the reference encoding is computed too and the better of the two is returned, so
// its error is never larger. Decisions for an edge type depend only on that edge's values,
// which keeps neighbours that share an edge decoding it identically.
#include <climits>
#include <cstdlib>
#include <cstring>

#include "dispc1_tables.h"

namespace microbake::dispc1 {
namespace {

using detail::FormatCode;
using detail::kMaxBlockValues;

struct BitWriter {
  uint8_t buf[136];
  void put(uint32_t pos, uint32_t width, uint32_t value) {
    uint64_t x;
    std::memcpy(&x, buf + (pos >> 3), 8);
    x |= uint64_t(value & ((1u << width) - 1)) << (pos & 7);
    std::memcpy(buf + (pos >> 3), &x, 8);
  }
};

// Appends fields in stream order (the corrections of a block are contiguous: anchors, then
// each level's vertices in bird order). The buffer must be zeroed; flush() before reading.
struct StreamWriter {
  uint8_t* out;  // at least 4 bytes of slack past the last field
  uint64_t acc = 0;
  uint32_t bits = 0, byte = 0;
  void put(uint32_t width, uint32_t value) {
    acc |= uint64_t(value & ((1u << width) - 1)) << bits;
    bits += width;
    if (bits >= 32) {
      const uint32_t low = uint32_t(acc);
      std::memcpy(out + byte, &low, 4);
      byte += 4;
      acc >>= 32;
      bits -= 32;
    }
  }
  void flush() {
    const uint32_t low = uint32_t(acc);
    std::memcpy(out + byte, &low, 4);
  }
};

struct Choice {
  int32_t c;
  uint32_t value;
  uint32_t err;
};

inline int64_t floor_div(int64_t a, int64_t b) {
  return a >= 0 ? a / b : -((-a + b - 1) / b);
}

// The correction c in [-2^(n-1), 2^(n-1)) whose decoded value (p + c 2^s) mod 2048 is
// closest to ref in plain integer distance; ties go to the lower c.
inline Choice best_correction(uint32_t p, uint32_t ref, uint32_t s, uint32_t n) {
  const int32_t lo = -(1 << (n - 1)), hi = (1 << (n - 1)) - 1;
  if (n + s <= 11) {
    // Fast path. The reachable values p + c 2^s span at most 2048, so ref has one image
    // p + d within reach (d = ref - p wrapped to [-1024, 1024)). When both neighbours of d on
    // the 2^s grid are in range and do not wrap, nothing else comes closer: a wrapped value
    // lies at least d + 1024 + 2^s away from ref.
    const int32_t d = int32_t((ref - p + 1024u) & 2047u) - 1024;
    const int32_t c0 = d >> s, c1 = c0 + 1;
    const int32_t x0 = int32_t(p) + (c0 << s), x1 = int32_t(p) + (c1 << s);
    if (d > -1024 && c0 >= lo && c1 <= hi && x0 >= 0 && x1 <= 2047) [[likely]] {
      const uint32_t e0 = uint32_t(int32_t(ref) - x0), e1 = uint32_t(x1 - int32_t(ref));
      const bool up = e1 < e0;  // ties to the lower correction
      return Choice{up ? c1 : c0, uint32_t(up ? x1 : x0), up ? e1 : e0};
    }
  }
  Choice best{lo, 0, UINT32_MAX};
  auto consider = [&](int64_t c) {
    if (c < lo || c > hi) return;
    const uint32_t value = (p + (uint32_t(int32_t(c)) << s)) & 2047u;
    const uint32_t err = uint32_t(std::abs(int32_t(ref) - int32_t(value)));
    if (err < best.err || (err == best.err && c < best.c)) best = {int32_t(c), value, err};
  };
  if (n <= 4 || s >= 11) {
    for (int32_t c = lo; c <= hi; ++c) consider(c);
    return best;
  }
  // p + c 2^s spans less than [-2048, 4096): |error| is V-shaped between the wrap points,
  // so its minimum is next to a target ref + 2048k or at a wrap point or a range end.
  const int64_t step = int64_t(1) << s;
  for (int64_t k = -1; k <= 1; ++k) {
    const int64_t c0 = floor_div(int64_t(ref) - int64_t(p) + 2048 * k, step);
    consider(c0), consider(c0 + 1);
  }
  for (int64_t m = -1; m <= 2; ++m) {
    const int64_t cb = -floor_div(int64_t(p) - 2048 * m, step);  // ceil((2048 m - p) / step)
    consider(cb), consider(cb - 1);
  }
  consider(lo), consider(hi);
  return best;
}

constexpr uint32_t kTrials = 2;  // shifts tried per type by the optimized rule

// Encodes levels 0..level of one block into w.buf (zeroed by the caller); returns the sum of
// squared errors. *diverged (optimized only) is set when a shift differs from the reference.
uint64_t encode_levels(const FormatCode& fc, uint32_t level, const uint16_t* ref, bool optimized, BitWriter& w,
                       uint16_t* dec, bool* diverged) {
  uint64_t sse = 0;
  StreamWriter sw{w.buf};
  for (uint32_t i = 0; i < 3; ++i) {
    dec[i] = ref[i];
    sw.put(11, ref[i]);
  }
  uint32_t pred[kMaxBlockValues];
  uint32_t shifts[6][4] = {};
  Choice tried[kTrials][kMaxBlockValues];
  for (uint32_t l = 1; l <= level; ++l) {
    const uint32_t first = vertex_count(l - 1), last = vertex_count(l);
    const uint32_t n = fc.width[l];
    const int32_t lo = -(1 << (n - 1)), hi = (1 << (n - 1)) - 1;
    for (uint32_t i = first; i < last; ++i) pred[i] = (uint32_t(dec[fc.v[i].a]) + dec[fc.v[i].b] + 1) >> 1;
    uint32_t shift[4] = {0, 0, 0, 0}, pick[4] = {0, 0, 0, 0};
    bool have_trials = false;
    if (fc.shift_width[l]) {
      const uint32_t max_shift = (1u << fc.shift_width[l]) - 1;
      int32_t dmin[4] = {INT_MAX, INT_MAX, INT_MAX, INT_MAX}, dmax[4] = {INT_MIN, INT_MIN, INT_MIN, INT_MIN};
      for (uint32_t i = first; i < last; ++i) {
        const int32_t d = int32_t(((ref[i] - pred[i] + 1024u) & 2047u)) - 1024;  // exact correction, wrapped
        const uint32_t t = fc.v[i].type;
        dmin[t] = d < dmin[t] ? d : dmin[t];
        dmax[t] = d > dmax[t] ? d : dmax[t];
      }
      for (uint32_t t = 0; t < 4; ++t) {
        uint32_t s = 0;
        while (s < max_shift && !((dmax[t] >> s) <= hi && (dmin[t] >> s) >= lo)) ++s;
        shift[t] = s;
      }
      if (optimized && (shift[0] | shift[1] | shift[2] | shift[3])) {
        // Each type's shift, from the reference one down by up to kTrials - 1, by least
        // squared error at this level; the choices are kept for the write below.
        uint64_t trial[4][kTrials] = {};
        for (uint32_t i = first; i < last; ++i) {
          const uint32_t t = fc.v[i].type;
          for (uint32_t o = 0; o < kTrials && o <= shift[t]; ++o) {
            const Choice ch = best_correction(pred[i], ref[i], shift[t] - o, n);
            tried[o][i] = ch;
            trial[t][o] += uint64_t(ch.err) * ch.err;
          }
        }
        for (uint32_t t = 0; t < 4; ++t) {
          uint32_t best = 0;
          for (uint32_t o = 1; o < kTrials && o <= shift[t]; ++o)
            if (trial[t][o] < trial[t][best]) best = o;
          if (best) *diverged = true;
          pick[t] = best;
          shift[t] -= best;
        }
        have_trials = true;
      }
      for (uint32_t t = 0; t < 4; ++t) shifts[l][t] = shift[t];
    }
    for (uint32_t i = first; i < last; ++i) {
      const detail::VertexCode& c = fc.v[i];
      const Choice ch = have_trials ? tried[pick[c.type]][i] : best_correction(pred[i], ref[i], shift[c.type], n);
      sw.put(n, uint32_t(ch.c));
      dec[i] = uint16_t(ch.value);
      sse += uint64_t(ch.err) * ch.err;
    }
  }
  sw.flush();
  for (uint32_t l = 1; l <= level; ++l)  // shift fields: the last 64 bits, after the stream
    if (fc.shift_width[l])
      for (uint32_t t = 0; t < 4; ++t) w.put(fc.shift_bit[l][t], fc.shift_width[l], shifts[l][t]);
  return sse;
}

// One block by one rule into w.buf (zeroed here): lvl3 is lossless, the others predicted.
uint64_t encode_rule(const FormatCode& fc, uint32_t level, const uint16_t* ref, bool optimized, BitWriter& w,
                     uint16_t* dec, bool* diverged) {
  std::memset(w.buf, 0, sizeof(w.buf));
  if (fc.level == 3) {
    for (uint32_t i = 0; i < vertex_count(level); ++i) {
      w.put(11 * i, 11, ref[i]);
      dec[i] = ref[i];
    }
    return 0;
  }
  return encode_levels(fc, level, ref, optimized, w, dec, diverged);
}

// Encodes a whole base triangle (bird order in and out) by one rule.
uint64_t encode_all(const FormatCode& fc, uint32_t level, const uint16_t* bird, bool optimized, uint8_t* data,
                    uint16_t* out, bool* diverged) {
  BitWriter w;
  if (level <= fc.level) {
    const uint64_t sse = encode_rule(fc, level, bird, optimized, w, out, diverged);
    std::memcpy(data, w.buf, fc.bytes);
    return sse;
  }
  const detail::SplitMap& m = *detail::split_map(level, fc.level);
  uint16_t local[kMaxBlockValues], dec[kMaxBlockValues];
  uint64_t sse = 0;
  for (uint32_t k = 0; k < m.blocks; ++k) {
    for (uint32_t i = 0; i < m.per_block; ++i) local[i] = bird[m.base[k][i]];
    sse += encode_rule(fc, fc.level, local, optimized, w, dec, diverged);
    std::memcpy(data + size_t(k) * fc.bytes, w.buf, fc.bytes);
    for (uint32_t i = 0; i < m.per_block; ++i) out[m.base[k][i]] = dec[i];
  }
  return sse;
}

// By strategy. Optimized: its own rule, and when that departs from the reference anywhere,
// the reference too, keeping the better. All blocks of a triangle follow one rule, so
// sibling blocks decode their shared edges alike.
uint64_t encode_strategy(const FormatCode& fc, uint32_t level, const uint16_t* bird, Strategy strategy, uint8_t* data,
                         uint16_t* out) {
  bool diverged = false;
  const uint64_t sse = encode_all(fc, level, bird, strategy == Strategy::Optimized, data, out, &diverged);
  if (!diverged) return sse;
  uint8_t data_ref[16 * 128];
  uint16_t out_ref[kMaxBlockValues];
  bool unused = false;
  const uint64_t sse_ref = encode_all(fc, level, bird, false, data_ref, out_ref, &unused);
  if (sse_ref > sse) return sse;
  std::memcpy(data, data_ref, size_t(block_count(BlockFormat(fc.level - 2), level)) * fc.bytes);
  std::memcpy(out, out_ref, vertex_count(level) * sizeof(uint16_t));
  return sse_ref;
}

}  // namespace

uint64_t encode_block(BlockFormat f, uint32_t level, const uint16_t* ref, Strategy strategy, uint8_t* block,
                      uint16_t* decoded) {
  uint16_t dec[kMaxBlockValues];
  const uint64_t sse = encode_strategy(detail::format_code(f), level, ref, strategy, block, dec);
  if (decoded) std::memcpy(decoded, dec, vertex_count(level) * sizeof(uint16_t));
  return sse;
}

uint64_t encode_triangle(BlockFormat f, uint32_t level, const uint16_t* ref, Layout layout, Strategy strategy,
                         uint8_t* data, uint16_t* decoded) {
  const uint32_t count = vertex_count(level);
  const uint16_t* order = detail::kOrders[level].bird_of_umajor;
  uint16_t bird[kMaxBlockValues], out[kMaxBlockValues];
  if (layout == Layout::BirdCurve) {
    std::memcpy(bird, ref, count * sizeof(uint16_t));
  } else {
    for (uint32_t i = 0; i < count; ++i) bird[order[i]] = ref[i];
  }
  const uint64_t sse = encode_strategy(detail::format_code(f), level, bird, strategy, data, out);
  if (decoded) {
    if (layout == Layout::BirdCurve) {
      std::memcpy(decoded, out, count * sizeof(uint16_t));
    } else {
      for (uint32_t i = 0; i < count; ++i) decoded[i] = out[order[i]];
    }
  }
  return sse;
}

}  // namespace microbake::dispc1
