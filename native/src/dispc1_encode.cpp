// DispC1 encoder. Closed loop, level by level, on the decoded coarser values (the decoder's
// predictions). Strategy::Reference is NVIDIA's rule (dispc1.md, "Encoding"), proven byte for
// byte by the enc_*.bin vectors. Strategy::Optimized also tries, at the finest level only and
// per vertex type, the reference shift and one less, and keeps the least squared error; if
// that departs from the reference anywhere, the reference encoding is made too (continued
// from the level where they part; rerun for a triangle of several blocks) and the better of
// the two is returned, so its error is never larger. Decisions for an edge type depend only
// on that edge's values, which keeps neighbours that share an edge decoding it identically.
// A sub-level block (level below the format's) is coded with the table of the shift fields
// NVIDIA's decoder reads for that level (dispc1_tables.h), so its shifts fit those fields and
// it decodes as computed.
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
// each level's vertices in bird order) into a zeroed buffer with 4 bytes of slack.
struct StreamWriter {
  uint64_t acc = 0;
  uint32_t bits = 0, byte = 0;
  void put(uint8_t* out, uint32_t width, uint32_t value) {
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
  void flush(uint8_t* out) const {
    const uint32_t low = uint32_t(acc);
    std::memcpy(out + byte, &low, 4);
  }
};

struct Choice {
  int32_t c;
  uint32_t value;
  uint32_t err;
};

// floor(a / 2^s): an arithmetic shift (gcc and clang shift signed values arithmetically; C++20
// defines it), not a division.
inline int64_t floor_shift(int64_t a, uint32_t s) {
  return a >> s;
}

// The correction c in [-2^(n-1), 2^(n-1)) whose decoded value (p + c 2^s) mod 2048 is
// closest to ref in plain integer distance; ties go to the lower c.
[[gnu::always_inline]] inline Choice best_correction(uint32_t p, uint32_t ref, uint32_t s, uint32_t n) {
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
  if (n + s >= 11) {
    // The 2^n corrections reach every value of p's class mod 2^s (all of them when s >= 11:
    // then every c gives p): the closest are the class members just below and above ref, and
    // each is reached by the corrections c = k (mod 2048 / 2^s); the lowest such c wins ties.
    // (White noise at lvl4's level 4, n = 5 and s = 7, spent half the encode in the search.)
    if (s >= 11) return Choice{lo, p, uint32_t(std::abs(int32_t(ref) - int32_t(p)))};
    const uint32_t step = 1u << s, classes = 2048u >> s;
    const uint32_t r = (ref - p) & (step - 1);  // ref - r is in p's class
    auto lowest_c = [&](uint32_t value) {       // the least c in range with (p + c 2^s) mod 2048 == value
      const uint32_t k = ((value - p) & 2047u) >> s;
      return lo + int32_t((k - uint32_t(lo)) & (classes - 1));
    };
    const bool has_below = ref >= r, has_above = ref + (step - r) <= 2047;
    const uint32_t e_below = r, e_above = step - r;
    if (has_below && (!has_above || e_below < e_above)) return Choice{lowest_c(ref - r), ref - r, e_below};
    if (!has_below || e_above < e_below) return Choice{lowest_c(ref + e_above), ref + e_above, e_above};
    const int32_t c0 = lowest_c(ref - r), c1 = lowest_c(ref + e_above);  // a tie: the lower c
    return c0 <= c1 ? Choice{c0, ref - r, e_below} : Choice{c1, ref + e_above, e_above};
  }
  Choice best{lo, 0, UINT32_MAX};
  auto consider = [&](int64_t c) {
    if (c < lo || c > hi) return;
    const uint32_t value = (p + (uint32_t(int32_t(c)) << s)) & 2047u;
    const uint32_t err = uint32_t(std::abs(int32_t(ref) - int32_t(value)));
    if (err < best.err || (err == best.err && c < best.c)) best = {int32_t(c), value, err};
  };
  if (n <= 4) {
    for (int32_t c = lo; c <= hi; ++c) consider(c);
    return best;
  }
  // p + c 2^s spans less than [-2048, 4096): |error| is V-shaped between the wrap points,
  // so its minimum is next to a target ref + 2048k or at a wrap point or a range end.
  for (int64_t k = -1; k <= 1; ++k) {
    const int64_t c0 = floor_shift(int64_t(ref) - int64_t(p) + 2048 * k, s);
    consider(c0), consider(c0 + 1);
  }
  for (int64_t m = -1; m <= 2; ++m) {
    const int64_t cb = -floor_shift(int64_t(p) - 2048 * m, s);  // ceil((2048 m - p) / step)
    consider(cb), consider(cb - 1);
  }
  consider(lo), consider(hi);
  return best;
}

constexpr uint32_t kTrials = 2;  // shifts tried per type by the optimized rule

// Everything an encoding has fixed after some levels; copyable, so the optimized rule can
// hand the reference rule its state at the first level where they part.
struct LevelState {
  BitWriter w;
  StreamWriter sw;
  uint64_t sse = 0;
  uint32_t shifts[6][4] = {};
  uint16_t dec[kMaxBlockValues];
};

// Writes level l's corrections from `choice` (per vertex) with the given shifts.
inline void write_level(const FormatCode& fc, uint32_t l, const Choice* choice, const uint32_t* shift, LevelState& st) {
  const uint32_t first = vertex_count(l - 1), last = vertex_count(l), n = fc.width[l];
  for (uint32_t t = 0; t < 4; ++t) st.shifts[l][t] = shift[t];
  StreamWriter sw = st.sw;  // locals: the loop keeps them in registers
  uint64_t sse = st.sse;
  uint8_t* out = st.w.buf;
  uint16_t* dec = st.dec;
  for (uint32_t i = first; i < last; ++i) {
    sw.put(out, n, uint32_t(choice[i].c));
    dec[i] = uint16_t(choice[i].value);
    sse += uint64_t(choice[i].err) * choice[i].err;
  }
  st.sw = sw;
  st.sse = sse;
}

// The two candidates of a 1-bit correction (c = -1 or 0) and the four of a 2-bit one, unrolled.
template <uint32_t N>
[[gnu::always_inline]] inline Choice small_correction(uint32_t p, uint32_t ref, uint32_t s) {
  constexpr int32_t lo = -(1 << (N - 1));
  Choice best{lo, (p + (uint32_t(lo) << s)) & 2047u, 0};
  best.err = uint32_t(std::abs(int32_t(ref) - int32_t(best.value)));
  for (int32_t c = lo + 1; c < -lo; ++c) {
    const uint32_t value = (p + (uint32_t(c) << s)) & 2047u;
    const uint32_t err = uint32_t(std::abs(int32_t(ref) - int32_t(value)));
    const bool better = err < best.err;
    best.c = better ? c : best.c;
    best.value = better ? value : best.value;
    best.err = better ? err : best.err;
  }
  return best;
}

// Corrections of vertices first..last-1 with each type's shift.
inline void fill_choices(const FormatCode& fc, uint32_t first, uint32_t last, uint32_t n, const uint32_t* pred,
                         const uint16_t* ref, const uint32_t* s, Choice* out) {
  if (n == 1) {
    for (uint32_t i = first; i < last; ++i) out[i] = small_correction<1>(pred[i], ref[i], s[fc.v[i].type]);
  } else if (n == 2) {
    for (uint32_t i = first; i < last; ++i) out[i] = small_correction<2>(pred[i], ref[i], s[fc.v[i].type]);
  } else {
    for (uint32_t i = first; i < last; ++i) out[i] = best_correction(pred[i], ref[i], s[fc.v[i].type], n);
  }
}

// A level of 1-bit corrections (lvl5's finest, 73 % of its vertices), in plain arrays so the
// compiler vectorizes it: per vertex the correction is -1 (value p - 2^s) or 0 (value p),
// whichever is closer, ties to -1. Writes the chosen bit (1 for -1), value and error.
inline void one_bit_level(const FormatCode& fc, uint32_t first, uint32_t last, const uint32_t* pred,
                          const uint16_t* ref, const uint32_t* shift, uint8_t* bit, uint16_t* value, uint16_t* err) {
  uint16_t step[4];
  for (uint32_t t = 0; t < 4; ++t) step[t] = uint16_t(shift[t] >= 11 ? 0 : (1u << shift[t]));  // 2^s mod 2048
  const uint16_t* m0 = fc.type_mask[0];
  const uint16_t* m1 = fc.type_mask[1];
  const uint16_t* m2 = fc.type_mask[2];
  const uint16_t* m3 = fc.type_mask[3];
  for (uint32_t i = first; i < last; ++i) {
    const uint16_t st = uint16_t((m0[i] & step[0]) | (m1[i] & step[1]) | (m2[i] & step[2]) | (m3[i] & step[3]));
    const int32_t p = int32_t(pred[i]), r = int32_t(ref[i]);
    const int32_t lo = (p - st) & 2047;
    const int32_t e_lo = r > lo ? r - lo : lo - r, e_hi = r > p ? r - p : p - r;
    const bool take_lo = e_lo <= e_hi;
    bit[i] = take_lo;
    value[i] = uint16_t(take_lo ? lo : p);
    err[i] = uint16_t(take_lo ? e_lo : e_hi);
  }
}

// Writes a 1-bit level into st: the reference choices, or with `optimized` (finest level
// only) each type's shift or one less, by least squared error; forks the reference into
// *fork on a departure like run_levels. Returns true when more levels follow. Every loop
// here is over plain arrays, so the compiler vectorizes them.
inline bool one_bit(const FormatCode& fc, uint32_t l, uint32_t level, uint32_t first, uint32_t last,
                    const uint32_t* pred, const uint16_t* ref, const uint32_t* shift, LevelState& st, LevelState* fork,
                    bool* diverged, bool optimized) {
  alignas(16) uint8_t bit0[kMaxBlockValues + 8], bit1[kMaxBlockValues + 8];
  alignas(16) uint16_t val0[kMaxBlockValues], val1[kMaxBlockValues], err0[kMaxBlockValues], err1[kMaxBlockValues];
  one_bit_level(fc, first, last, pred, ref, shift, bit0, val0, err0);
  uint32_t chosen[4] = {shift[0], shift[1], shift[2], shift[3]};
  bool departs = false;
  if (optimized && l == level && (shift[0] | shift[1] | shift[2] | shift[3])) {
    uint32_t down[4];
    for (uint32_t t = 0; t < 4; ++t) down[t] = shift[t] ? shift[t] - 1 : 0;
    one_bit_level(fc, first, last, pred, ref, down, bit1, val1, err1);
    // Per type squared errors: the edge types from their short slot lists, the interior as
    // the rest of a vectorized total.
    uint32_t total0 = 0, total1 = 0;  // at most 561 * 2047^2 < 2^32
    for (uint32_t k = first; k < last; ++k) {
      total0 += uint32_t(int32_t(err0[k]) * err0[k]);
      total1 += uint32_t(int32_t(err1[k]) * err1[k]);
    }
    uint64_t sse0[4] = {total0, 0, 0, 0}, sse1[4] = {total1, 0, 0, 0};
    for (uint32_t t = 1; t < 4; ++t) {
      for (uint32_t j = 0; j < fc.edge_count[l][t]; ++j) {
        const uint32_t k = fc.edge_slot[l][t][j];
        sse0[t] += uint32_t(err0[k]) * err0[k];
        sse1[t] += uint32_t(err1[k]) * err1[k];
      }
      sse0[0] -= sse0[t];
      sse1[0] -= sse1[t];
    }
    for (uint32_t t = 0; t < 4; ++t)
      if (shift[t] >= 1 && sse1[t] < sse0[t]) chosen[t] = down[t], departs = true;
  }
  auto write = [&](LevelState& into, const uint32_t* shifts, bool mixed) {
    for (uint32_t t = 0; t < 4; ++t) into.shifts[l][t] = shifts[t];
    alignas(16) uint8_t bits[kMaxBlockValues + 8];
    uint32_t sse = 0;
    if (mixed) {
      uint16_t alt[4];
      for (uint32_t t = 0; t < 4; ++t) alt[t] = shifts[t] != shift[t] ? 0xFFFF : 0;
      const uint16_t *m0 = fc.type_mask[0], *m1 = fc.type_mask[1], *m2 = fc.type_mask[2], *m3 = fc.type_mask[3];
      for (uint32_t k = first; k < last; ++k) {
        const uint16_t a = uint16_t((m0[k] & alt[0]) | (m1[k] & alt[1]) | (m2[k] & alt[2]) | (m3[k] & alt[3]));
        const uint32_t e = uint16_t((err1[k] & a) | (err0[k] & ~a));
        bits[k] = uint8_t((bit1[k] & a) | (bit0[k] & ~a));
        into.dec[k] = uint16_t((val1[k] & a) | (val0[k] & ~a));
        sse += e * e;
      }
    } else {
      for (uint32_t k = first; k < last; ++k) {
        bits[k] = bit0[k];
        into.dec[k] = val0[k];
        sse += uint32_t(err0[k]) * err0[k];
      }
    }
    into.sse += sse;
    // eight 0/1 bytes -> one byte, first vertex in bit 0
    StreamWriter sw = into.sw;
    uint32_t k = first;
    for (; k + 8 <= last; k += 8) {
      uint64_t x;
      std::memcpy(&x, bits + k, 8);
      sw.put(into.w.buf, 8, uint32_t((x * 0x0102040810204080ull) >> 56));
    }
    for (; k < last; ++k) sw.put(into.w.buf, 1, bits[k]);
    into.sw = sw;
  };
  if (departs && fork && !*diverged) {
    *fork = st;
    write(*fork, shift, false);
    fork->shifts[0][0] = l;
  }
  *diverged = *diverged || departs;
  write(st, chosen, departs);
  return l != level;
}

// Encodes levels from..level into st (levels below `from` already in it). With `fork`
// (optimized rule only), at the first level whose shifts depart from the reference, the
// reference rule's state after that level is copied to *fork and *diverged set.
template <bool optimized>
bool run_levels(const FormatCode& fc, uint32_t level, const uint16_t* ref, LevelState& st, uint32_t from,
                LevelState* fork, bool* diverged, uint64_t budget) {
  uint32_t pred[kMaxBlockValues];
  Choice tried[kTrials][kMaxBlockValues];
  for (uint32_t l = from; l <= level; ++l) {
    const uint32_t first = vertex_count(l - 1), last = vertex_count(l);
    const uint32_t n = fc.width[l];
    const int32_t lo = -(1 << (n - 1)), hi = (1 << (n - 1)) - 1;
    uint32_t shift[4] = {0, 0, 0, 0};
    if (fc.shift_width[l]) {
      const uint32_t max_shift = (1u << fc.shift_width[l]) - 1;
      int32_t dmin[4] = {INT_MAX, INT_MAX, INT_MAX, INT_MAX}, dmax[4] = {INT_MIN, INT_MIN, INT_MIN, INT_MIN};
      for (uint32_t i = first; i < last; ++i) {
        const detail::VertexCode& c = fc.v[i];
        pred[i] = (uint32_t(st.dec[c.a]) + st.dec[c.b] + 1) >> 1;
        const int32_t d = int32_t(((ref[i] - pred[i] + 1024u) & 2047u)) - 1024;  // exact correction, wrapped
        dmin[c.type] = d < dmin[c.type] ? d : dmin[c.type];
        dmax[c.type] = d > dmax[c.type] ? d : dmax[c.type];
      }
      for (uint32_t t = 0; t < 4; ++t) {
        uint32_t sh = 0;
        while (sh < max_shift && !((dmax[t] >> sh) <= hi && (dmin[t] >> sh) >= lo)) ++sh;
        shift[t] = sh;
      }
    } else {
      for (uint32_t i = first; i < last; ++i) pred[i] = (uint32_t(st.dec[fc.v[i].a]) + st.dec[fc.v[i].b] + 1) >> 1;
    }
    if (n == 1) {  // lvl5's finest level: vectorized, and the optimized rule's choice
      if (one_bit(fc, l, level, first, last, pred, ref, shift, st, optimized ? fork : nullptr, diverged, optimized))
        continue;
      return st.sse > budget;
    }
    fill_choices(fc, first, last, n, pred, ref, shift, tried[0]);
    // The optimized rule re-chooses only the finest level's shifts: that level holds most of
    // the vertices and most of the error, and a departure there needs no reference rerun
    // (the reference cannot catch up after its last level). Re-choosing every level cuts
    // more error at about twice the instructions (docs/benchmarks.md, "DispC1").
    if (!optimized || !(shift[0] | shift[1] | shift[2] | shift[3]) || l != level) {
      write_level(fc, l, tried[0], shift, st);
      if (st.sse > budget) return true;
      continue;
    }
    // Each type's shift: the reference one or one less, whichever has the least squared
    // error at this level. A type's trial stops once its error reaches the reference's (it
    // can no longer be less): where the reference shift is the least that fits (white noise),
    // the smaller shift leaves corrections out of range and loses after a few vertices.
    uint64_t trial[4][kTrials] = {};
    for (uint32_t i = first; i < last; ++i) trial[fc.v[i].type][0] += uint64_t(tried[0][i].err) * tried[0][i].err;
    uint32_t live = 0;
    for (uint32_t t = 0; t < 4; ++t) live |= uint32_t(shift[t] >= 1) << t;
    for (uint32_t i = first; i < last && live; ++i) {
      const uint32_t t = fc.v[i].type;
      if (!(live >> t & 1)) continue;
      const Choice c = n == 2 ? small_correction<2>(pred[i], ref[i], shift[t] - 1)
                              : best_correction(pred[i], ref[i], shift[t] - 1, n);
      tried[1][i] = c;
      trial[t][1] += uint64_t(c.err) * c.err;
      if (trial[t][1] >= trial[t][0]) live &= ~(1u << t);
    }
    uint32_t chosen[4], pick[4];
    bool departs = false;
    for (uint32_t t = 0; t < 4; ++t) {
      pick[t] = (live >> t & 1) && trial[t][1] < trial[t][0];
      chosen[t] = shift[t] - pick[t];
      departs = departs || pick[t];
    }
    if (departs && fork && !*diverged) {
      *fork = st;
      write_level(fc, l, tried[0], shift, *fork);
      fork->shifts[0][0] = l;  // where the reference goes on (level 0 has no shift fields)
    }
    *diverged = *diverged || departs;
    Choice* mixed = tried[0];
    if (departs)
      for (uint32_t i = first; i < last; ++i)
        if (pick[fc.v[i].type]) mixed[i] = tried[1][i];
    write_level(fc, l, mixed, chosen, st);
    if (st.sse > budget) return true;
  }
  return false;
}

void finish(const FormatCode& fc, uint32_t level, LevelState& st) {
  st.sw.flush(st.w.buf);
  for (uint32_t l = 1; l <= level; ++l)  // shift fields: the last 64 bits, after the stream
    if (fc.shift_width[l])
      for (uint32_t t = 0; t < 4; ++t) st.w.put(fc.shift_bit[l][t], fc.shift_width[l], st.shifts[l][t]);
}

enum class Rule { Reference, Optimized, BestOfBoth };

// What BestOfBoth knows of the reference rule's encoding when it kept another one.
struct ReferenceOut {
  uint16_t* dec;      // receives the reference's decoded values (bird order), or nullptr
  bool done = false;  // dec holds them
  bool over = false;  // the reference went past the budget
  uint64_t sse = 0;   // its squared error, when done
};

// Encodes levels 0..level of one block into w; returns the sum of squared errors.
// Optimized: the optimized rule alone (*diverged tells whether it departed from the
// reference). BestOfBoth: when the optimized rule departs, the reference is continued from the
// level where they part, and the better of the two is kept (ties: the reference); *diverged
// tells whether what it kept differs from the reference's.
uint64_t encode_levels(const FormatCode& fc, uint32_t level, const uint16_t* ref, Rule rule, BitWriter& w,
                       uint16_t* dec, bool* diverged, uint64_t budget, bool* aborted, ReferenceOut* ref_out) {
  LevelState st;
  std::memset(st.w.buf, 0, sizeof(st.w.buf));
  for (uint32_t i = 0; i < 3; ++i) {
    st.dec[i] = ref[i];
    st.sw.put(st.w.buf, 11, ref[i]);
  }
  LevelState fork;
  bool parted = false, st_aborted;
  if (rule == Rule::Reference)
    st_aborted = run_levels<false>(fc, level, ref, st, 1, nullptr, &parted, budget);
  else
    st_aborted = run_levels<true>(fc, level, ref, st, 1, rule == Rule::BestOfBoth ? &fork : nullptr, &parted, budget);
  if (parted && rule == Rule::BestOfBoth) {
    const uint32_t from = fork.shifts[0][0] + 1;
    fork.shifts[0][0] = 0;
    // The reference's error so far is a lower bound of its total: if the optimized total is
    // already within it, the reference cannot win and need not be finished.
    bool fork_complete = from > level, fork_aborted = fork.sse > budget;
    if (st_aborted || st.sse >= fork.sse) {
      bool unused = false;
      fork_aborted = fork_aborted || run_levels<false>(fc, level, ref, fork, from, nullptr, &unused, budget);
      fork_complete = true;
      if (!fork_aborted && (st_aborted || fork.sse <= st.sse)) st = fork, st_aborted = false, parted = false;
    }
    if (ref_out && parted) {
      ref_out->over = fork_aborted;
      ref_out->done = fork_complete && !fork_aborted && ref_out->dec;
      if (ref_out->done) std::memcpy(ref_out->dec, fork.dec, vertex_count(level) * sizeof(uint16_t));
      ref_out->sse = fork.sse;
    }
  }
  *diverged = *diverged || parted;
  if (st_aborted) return *aborted = true, st.sse;
  finish(fc, level, st);
  std::memcpy(w.buf, st.w.buf, sizeof(w.buf));
  std::memcpy(dec, st.dec, vertex_count(level) * sizeof(uint16_t));
  return st.sse;
}

// One block by one rule into w.buf (zeroed here): lvl3 is lossless, the others predicted.
uint64_t encode_rule(const FormatCode& fc, uint32_t level, const uint16_t* ref, Rule rule, BitWriter& w, uint16_t* dec,
                     bool* diverged, uint64_t budget, bool* aborted, ReferenceOut* ref_out = nullptr) {
  std::memset(w.buf, 0, sizeof(w.buf));
  if (fc.level == 3) {
    for (uint32_t i = 0; i < vertex_count(level); ++i) {
      w.put(11 * i, 11, ref[i]);
      dec[i] = ref[i];
    }
    return 0;
  }
  return encode_levels(fc, level, ref, rule, w, dec, diverged, budget, aborted, ref_out);
}

// Encodes a whole base triangle (bird order in and out) by one rule.
uint64_t encode_all(const FormatCode& fc, uint32_t level, const uint16_t* bird, Rule rule, uint8_t* data, uint16_t* out,
                    bool* diverged, uint64_t budget, bool* aborted, ReferenceOut* ref_out = nullptr) {
  BitWriter w;
  if (level <= fc.level) {
    const uint64_t sse = encode_rule(fc, level, bird, rule, w, out, diverged, budget, aborted, ref_out);
    std::memcpy(data, w.buf, fc.bytes);
    return sse;
  }
  const detail::SplitMap& m = *detail::split_map(level, fc.level);
  uint16_t local[kMaxBlockValues], dec[kMaxBlockValues];
  uint64_t sse = 0;
  for (uint32_t k = 0; k < m.blocks; ++k) {
    for (uint32_t i = 0; i < m.per_block; ++i) local[i] = bird[m.base[k][i]];
    sse += encode_rule(fc, fc.level, local, rule, w, dec, diverged, budget, aborted);
    if (*aborted) return sse;
    std::memcpy(data + size_t(k) * fc.bytes, w.buf, fc.bytes);
    for (uint32_t i = 0; i < m.per_block; ++i) out[m.base[k][i]] = dec[i];
  }
  return sse;
}

// By strategy. Optimized: its own rule, and when that departs from the reference anywhere,
// the reference too, keeping the better. All blocks of a triangle follow one rule, so
// sibling blocks decode their shared edges alike.
// *same: the result is the reference rule's; when it is not, *ref_out (optional) says what is
// known of the reference's encoding.
uint64_t encode_strategy(const FormatCode& fc, uint32_t level, const uint16_t* bird, Strategy strategy, uint8_t* data,
                         uint16_t* out, uint64_t budget, bool* aborted, bool* same, ReferenceOut* ref_out = nullptr) {
  bool diverged = false;
  *same = true;
  if (strategy == Strategy::Reference)
    return encode_all(fc, level, bird, Rule::Reference, data, out, &diverged, budget, aborted);
  if (level <= fc.level) {  // one block
    const uint64_t sse = encode_all(fc, level, bird, Rule::BestOfBoth, data, out, &diverged, budget, aborted, ref_out);
    *same = !diverged;
    return sse;
  }
  // Several blocks: one rule for all of them, so sibling blocks decode shared edges alike.
  bool opt_aborted = false;
  const uint64_t sse = encode_all(fc, level, bird, Rule::Optimized, data, out, &diverged, budget, &opt_aborted);
  if (!diverged && !opt_aborted) return sse;
  *same = false;
  uint8_t data_ref[16 * 128];
  uint16_t out_ref[kMaxBlockValues];
  bool ref_aborted = false;
  const uint64_t sse_ref =
      encode_all(fc, level, bird, Rule::Reference, data_ref, out_ref, &diverged, budget, &ref_aborted);
  if (ref_aborted && opt_aborted) return *aborted = true, sse;
  if (ref_aborted || (!opt_aborted && sse_ref > sse)) {
    if (ref_out) {
      ref_out->over = ref_aborted;
      ref_out->done = !ref_aborted && ref_out->dec;
      if (ref_out->done) std::memcpy(ref_out->dec, out_ref, vertex_count(level) * sizeof(uint16_t));
      ref_out->sse = sse_ref;
    }
    return sse;
  }
  *same = true;
  std::memcpy(data, data_ref, size_t(block_count(BlockFormat(fc.level - 2), level)) * fc.bytes);
  std::memcpy(out, out_ref, vertex_count(level) * sizeof(uint16_t));
  return sse_ref;
}

}  // namespace

namespace detail {
uint64_t encode_bird_triangle(BlockFormat f, uint32_t level, const uint16_t* bird, Strategy strategy,
                              uint64_t block_budget, uint8_t* data, uint16_t* decoded, bool* aborted,
                              ReferenceResult* reference) {
  *aborted = false;
  bool same;
  ReferenceOut ref_out{reference ? reference->decoded : nullptr};
  const uint64_t sse = encode_strategy(format_code(f, level), level, bird, strategy, data, decoded, block_budget,
                                       aborted, &same, &ref_out);
  if (reference) {
    reference->same = same || *aborted;  // aborted: both went past the budget
    reference->over = !same && ref_out.over;
    reference->done = !same && ref_out.done;
    reference->sse = ref_out.sse;
  }
  return sse;
}
}  // namespace detail

uint64_t encode_block(BlockFormat f, uint32_t level, const uint16_t* ref, Strategy strategy, uint8_t* block,
                      uint16_t* decoded) {
  uint16_t dec[kMaxBlockValues];
  bool aborted = false, same;
  const uint64_t sse =
      encode_strategy(detail::format_code(f, level), level, ref, strategy, block, dec, UINT64_MAX, &aborted, &same);
  if (decoded) std::memcpy(decoded, dec, vertex_count(level) * sizeof(uint16_t));
  return sse;
}

uint64_t encode_triangle(BlockFormat f, uint32_t level, const uint16_t* ref, Layout layout, Strategy strategy,
                         uint8_t* data, uint16_t* decoded) {
  const uint32_t count = vertex_count(level);
  const uint16_t* order = detail::kOrders[level].bird_of_umajor;
  uint16_t bird[kMaxBlockValues] = {}, out[kMaxBlockValues];  // (zeroed: gcc cannot see the layout fill covers it)
  if (layout == Layout::BirdCurve) {
    std::memcpy(bird, ref, count * sizeof(uint16_t));
  } else {
    for (uint32_t i = 0; i < count; ++i) bird[order[i]] = ref[i];
  }
  bool aborted = false, same;
  const uint64_t sse =
      encode_strategy(detail::format_code(f, level), level, bird, strategy, data, out, UINT64_MAX, &aborted, &same);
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
