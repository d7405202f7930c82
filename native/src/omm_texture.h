// Internal to native/src (omm_bake.cpp): one alpha image as the OMM baker samples it —
// addressing (wrap, mirror, clamp, border, mirror-once) per axis over integer texel indices,
// a min/max pyramid and per-cell side bit maps, each built per tile on first use, shared by
// the call's threads. Header
// only: the baker's hot loops call into it per node.
#pragma once

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <memory>
#include <thread>
#include <type_traits>
#include <vector>

#include "microbake/omm.h"
#include "microbake/pages.h"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

// Internal linkage, as when this lived in omm_bake.cpp (its one includer): the compiler
// inlines and specialises these for the baker exactly as before the split.
namespace microbake::omm {
namespace {

int64_t floor_div(int64_t a, int64_t b) {
  int64_t q = a / b;
  if ((a % b != 0) && ((a < 0) != (b < 0))) --q;
  return q;
}
int64_t mod(int64_t a, int64_t b) {
  if (a >= 0 && a < b) return a;  // the usual case, without a division
  return a - floor_div(a, b) * b;
}

// One axis of an address mode over n texels.
struct Axis {
  Address mode;
  int64_t n;

  // Texel index for integer coordinate i, or -1 for the border.
  int64_t map(int64_t i) const {
    switch (mode) {
      case Address::Wrap: return mod(i, n);
      case Address::Mirror: {
        const int64_t k = mod(i, 2 * n);
        return k < n ? k : 2 * n - 1 - k;
      }
      case Address::Clamp: return std::clamp<int64_t>(i, 0, n - 1);
      case Address::Border: return i < 0 || i >= n ? -1 : i;
      case Address::MirrorOnce: {
        const int64_t k = i < 0 ? -i - 1 : i;
        return std::min(k, n - 1);
      }
    }
    return 0;
  }

  // The texel indices that coordinates a..b (a <= b) reach: up to two intervals, and
  // whether the border is reached.
  struct Span {
    int64_t lo[2], hi[2];
    int count;
    bool border;
  };
  Span span(int64_t a, int64_t b) const {
    Span s{{0, 0}, {0, 0}, 0, false};
    auto add = [&](int64_t lo, int64_t hi) { s.lo[s.count] = lo, s.hi[s.count] = hi, ++s.count; };
    switch (mode) {
      case Address::Wrap: {
        if (b - a + 1 >= n) return add(0, n - 1), s;
        const int64_t a2 = mod(a, n), b2 = a2 + (b - a);
        if (b2 < n) {
          add(a2, b2);
        } else {
          add(a2, n - 1);
          add(0, b2 - n);
        }
        return s;
      }
      case Address::Clamp: return add(map(a), map(b)), s;
      case Address::Border: {
        s.border = a < 0 || b >= n;
        const int64_t lo = std::max<int64_t>(a, 0), hi = std::min<int64_t>(b, n - 1);
        if (lo <= hi) add(lo, hi);
        return s;
      }
      case Address::Mirror:
      case Address::MirrorOnce: {
        // The image of a run of coordinates is one run of texels (neighbours map to equal or
        // neighbouring texels): its ends are among the run's ends and the turning points.
        if (b - a + 1 >= 2 * n) return add(0, n - 1), s;
        int64_t lo = std::min(map(a), map(b)), hi = std::max(map(a), map(b));
        for (int64_t k = floor_div(a, n) + 1; k * n <= b; ++k) {  // turning points k n - 1 | k n
          lo = std::min({lo, map(k * n - 1), map(k * n)});
          hi = std::max({hi, map(k * n - 1), map(k * n)});
        }
        return add(lo, hi), s;
      }
    }
    return s;
  }
};

// Min and max of each 2 x 2 block of two rows of the level below: mn[x] = min(n0[2x],
// n0[2x+1], n1[2x], n1[2x+1]) over its minima rows n0, n1, mx[x] likewise over its maxima
// rows m0, m1, for x < n. SSE2 (baseline x86-64) for bytes and floats.
inline void pair_reduce(const uint8_t* n0, const uint8_t* n1, const uint8_t* m0, const uint8_t* m1, uint8_t* mn,
                        uint8_t* mx, uint32_t n) {
  uint32_t x = 0;
#if defined(__SSE2__)
  const __m128i low = _mm_set1_epi16(0x00FF);
  auto load = [](const uint8_t* p) { return _mm_loadu_si128(reinterpret_cast<const __m128i*>(p)); };
  // each 16-bit lane: its two bytes reduced into the low byte (then packed)
  auto pmin = [&](__m128i v) { return _mm_and_si128(_mm_min_epu8(v, _mm_srli_epi16(v, 8)), low); };
  auto pmax = [&](__m128i v) { return _mm_and_si128(_mm_max_epu8(v, _mm_srli_epi16(v, 8)), low); };
  for (; x + 16 <= n; x += 16) {
    const __m128i lo0 = _mm_min_epu8(load(n0 + 2 * x), load(n1 + 2 * x));
    const __m128i lo1 = _mm_min_epu8(load(n0 + 2 * x + 16), load(n1 + 2 * x + 16));
    const __m128i hi0 = _mm_max_epu8(load(m0 + 2 * x), load(m1 + 2 * x));
    const __m128i hi1 = _mm_max_epu8(load(m0 + 2 * x + 16), load(m1 + 2 * x + 16));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(mn + x), _mm_packus_epi16(pmin(lo0), pmin(lo1)));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(mx + x), _mm_packus_epi16(pmax(hi0), pmax(hi1)));
  }
  for (; x + 8 <= n; x += 8) {
    const __m128i lo = _mm_min_epu8(load(n0 + 2 * x), load(n1 + 2 * x));
    const __m128i hi = _mm_max_epu8(load(m0 + 2 * x), load(m1 + 2 * x));
    _mm_storel_epi64(reinterpret_cast<__m128i*>(mn + x), _mm_packus_epi16(pmin(lo), pmin(lo)));
    _mm_storel_epi64(reinterpret_cast<__m128i*>(mx + x), _mm_packus_epi16(pmax(hi), pmax(hi)));
  }
#endif
  for (; x < n; ++x) {
    mn[x] = std::min(std::min(n0[2 * x], n0[2 * x + 1]), std::min(n1[2 * x], n1[2 * x + 1]));
    mx[x] = std::max(std::max(m0[2 * x], m0[2 * x + 1]), std::max(m1[2 * x], m1[2 * x + 1]));
  }
}
inline void pair_reduce(const float* n0, const float* n1, const float* m0, const float* m1, float* mn, float* mx,
                        uint32_t n) {
  uint32_t x = 0;
#if defined(__SSE2__)
  for (; x + 4 <= n; x += 4) {
    const __m128 lo0 = _mm_min_ps(_mm_loadu_ps(n0 + 2 * x), _mm_loadu_ps(n1 + 2 * x));
    const __m128 lo1 = _mm_min_ps(_mm_loadu_ps(n0 + 2 * x + 4), _mm_loadu_ps(n1 + 2 * x + 4));
    const __m128 hi0 = _mm_max_ps(_mm_loadu_ps(m0 + 2 * x), _mm_loadu_ps(m1 + 2 * x));
    const __m128 hi1 = _mm_max_ps(_mm_loadu_ps(m0 + 2 * x + 4), _mm_loadu_ps(m1 + 2 * x + 4));
    _mm_storeu_ps(mn + x, _mm_min_ps(_mm_shuffle_ps(lo0, lo1, _MM_SHUFFLE(2, 0, 2, 0)),
                                     _mm_shuffle_ps(lo0, lo1, _MM_SHUFFLE(3, 1, 3, 1))));
    _mm_storeu_ps(mx + x, _mm_max_ps(_mm_shuffle_ps(hi0, hi1, _MM_SHUFFLE(2, 0, 2, 0)),
                                     _mm_shuffle_ps(hi0, hi1, _MM_SHUFFLE(3, 1, 3, 1))));
  }
#endif
  for (; x < n; ++x) {
    mn[x] = std::min(std::min(n0[2 * x], n0[2 * x + 1]), std::min(n1[2 * x], n1[2 * x + 1]));
    mx[x] = std::max(std::max(m0[2 * x], m0[2 * x + 1]), std::max(m1[2 * x], m1[2 * x + 1]));
  }
}

// Runs `build` once per state flag (0 unbuilt, 1 building, 2 ready): the first thread to
// claim it builds and publishes, the others wait for it. What is built is a function of the
// input alone, so the result never depends on which thread built it.
template <class Build>
void once(std::atomic<uint8_t>& state, Build&& build) {
  if (state.load(std::memory_order_acquire) == 2) return;
  uint8_t expected = 0;
  if (state.compare_exchange_strong(expected, 1, std::memory_order_acquire)) {
    build();
    state.store(2, std::memory_order_release);
    return;
  }
  while (state.load(std::memory_order_acquire) != 2) std::this_thread::yield();
}

// The min/max pyramid of one image, built lazily: level k holds min/max of 2^k x 2^k texels
// (level 0 is the image itself). Levels 1..kTileLog are built per tile of 2^kTileLog x
// 2^kTileLog texels on its first use; each coarser cell on its first use from its four
// children. So a call pays for the texels its triangles reach, not for the whole image.
// Thread-safe: concurrent readers share what is built.
template <class T>
class Pyramid {
 public:
  static constexpr uint32_t kTileLog = 5;

  Pyramid(const T* texels, uint32_t w, uint32_t h) : tex_(texels) {
    levels_.push_back({w, h, nullptr, nullptr, nullptr});
    while (w > 1 || h > 1) {
      w = (w + 1) / 2, h = (h + 1) / 2;
      const size_t n = size_t(w) * h;
      // uninitialised: a page is touched only when a tile or cell on it is built
      Level l{w, h, std::unique_ptr<T[]>(new T[n]), std::unique_ptr<T[]>(new T[n]), nullptr};
      if (levels_.size() > kTileLog) l.state.reset(new std::atomic<uint8_t>[n]());
      levels_.push_back(std::move(l));
    }
    top_tile_level_ = std::min<uint32_t>(kTileLog, uint32_t(levels_.size() - 1));
    const Level& top = levels_[top_tile_level_];
    tiles_x_ = levels_.size() > kTileLog ? top.w : 1;
    tiles_.reset(new std::atomic<uint8_t>[size_t(tiles_x_) * (levels_.size() > kTileLog ? top.h : 1)]());
  }

  size_t levels() const { return levels_.size(); }
  uint32_t width(size_t k) const { return levels_[k].w; }

  // Min/max over cells [x0, x1] x [y0, y1] (valid) of level k, building what it reads.
  void range(uint32_t k, int64_t x0, int64_t x1, int64_t y0, int64_t y1, double& lo, double& hi) const {
    const Level& l = levels_[k];
    if (k == 0) {
      for (int64_t y = y0; y <= y1; ++y)
        for (int64_t x = x0; x <= x1; ++x) {
          const T v = tex_[size_t(y) * l.w + size_t(x)];
          lo = std::min(lo, double(v)), hi = std::max(hi, double(v));
        }
      return;
    }
    if (k <= kTileLog) {  // the tiles holding the cells (usually one)
      const uint32_t s = top_tile_level_ - k;
      for (int64_t ty = y0 >> s; ty <= (y1 >> s); ++ty)
        for (int64_t tx = x0 >> s; tx <= (x1 >> s); ++tx) tile(uint32_t(tx), uint32_t(ty));
    }
    T mn = std::numeric_limits<T>::max(), mx = std::numeric_limits<T>::lowest();
    for (int64_t y = y0; y <= y1; ++y)
      for (int64_t x = x0; x <= x1; ++x) {
        if (k > kTileLog) cell(k, uint32_t(x), uint32_t(y));
        const size_t at = size_t(y) * l.w + size_t(x);
        mn = std::min(mn, l.mn[at]), mx = std::max(mx, l.mx[at]);
      }
    lo = std::min(lo, double(mn)), hi = std::max(hi, double(mx));
  }

 private:
  struct Level {
    uint32_t w, h;
    std::unique_ptr<T[]> mn, mx;                    // written by the builds before they publish
    std::unique_ptr<std::atomic<uint8_t>[]> state;  // per cell, levels above kTileLog
  };

  void tile(uint32_t tx, uint32_t ty) const {
    std::atomic<uint8_t>& state = tiles_[size_t(ty) * tiles_x_ + tx];
    if (state.load(std::memory_order_acquire) != 2) [[unlikely]]
      once(state, [&] { build_tile(tx, ty); });
  }
  void cell(uint32_t k, uint32_t x, uint32_t y) const {
    std::atomic<uint8_t>& state = levels_[k].state[size_t(y) * levels_[k].w + x];
    if (state.load(std::memory_order_acquire) != 2) [[unlikely]]
      once(state, [&] { build_cell(k, x, y); });
  }
  void ensure(uint32_t k, uint32_t x, uint32_t y) const {
    if (k <= kTileLog) {
      const uint32_t s = top_tile_level_ - k;
      return tile(x >> s, y >> s);
    }
    cell(k, x, y);
  }

  // Levels 1..kTileLog (or the top) of one tile, each from the one below.
  void build_tile(uint32_t tx, uint32_t ty) const {
    const uint32_t top = top_tile_level_;
    for (uint32_t k = 1; k <= top; ++k) {
      const Level &l = levels_[k], &c = levels_[k - 1];
      const T* cmn = k == 1 ? tex_ : c.mn.get();
      const T* cmx = k == 1 ? tex_ : c.mx.get();
      const uint32_t s = top - k;
      const uint32_t xa = tx << s, xb = std::min(l.w, (tx + 1) << s);
      const uint32_t ya = ty << s, yb = std::min(l.h, (ty + 1) << s);
      // the pairs inside the level below: vectorised; its odd last column or row clamps
      const uint32_t xfull = std::clamp(c.w / 2, xa, xb);
      for (uint32_t y = ya; y < yb; ++y) {
        const size_t r0 = size_t(2 * y) * c.w, r1 = size_t(std::min(2 * y + 1, c.h - 1)) * c.w;
        if (xfull > xa)
          pair_reduce(cmn + r0 + 2 * xa, cmn + r1 + 2 * xa, cmx + r0 + 2 * xa, cmx + r1 + 2 * xa,
                      &l.mn[size_t(y) * l.w + xa], &l.mx[size_t(y) * l.w + xa], xfull - xa);
        for (uint32_t x = xfull; x < xb; ++x) {
          const uint32_t x0 = 2 * x, x1 = std::min(2 * x + 1, c.w - 1);
          l.mn[size_t(y) * l.w + x] =
              std::min(std::min(cmn[r0 + x0], cmn[r0 + x1]), std::min(cmn[r1 + x0], cmn[r1 + x1]));
          l.mx[size_t(y) * l.w + x] =
              std::max(std::max(cmx[r0 + x0], cmx[r0 + x1]), std::max(cmx[r1 + x0], cmx[r1 + x1]));
        }
      }
    }
  }

  // One cell above the tiles, from its (up to) four children.
  void build_cell(uint32_t k, uint32_t x, uint32_t y) const {
    const Level &l = levels_[k], &c = levels_[k - 1];
    T mn = std::numeric_limits<T>::max(), mx = std::numeric_limits<T>::lowest();
    for (uint32_t cy = 2 * y; cy <= std::min(2 * y + 1, c.h - 1); ++cy)
      for (uint32_t cx = 2 * x; cx <= std::min(2 * x + 1, c.w - 1); ++cx) {
        ensure(k - 1, cx, cy);
        mn = std::min(mn, c.mn[size_t(cy) * c.w + cx]);
        mx = std::max(mx, c.mx[size_t(cy) * c.w + cx]);
      }
    l.mn[size_t(y) * l.w + x] = mn;
    l.mx[size_t(y) * l.w + x] = mx;
  }

  const T* tex_;
  std::vector<Level> levels_;
  uint32_t top_tile_level_ = 0;  // min(kTileLog, the top level): what a tile build fills
  uint32_t tiles_x_ = 1;
  std::unique_ptr<std::atomic<uint8_t>[]> tiles_;
};

// Per cell (i, j) of the bilinear centre grid whose four texels (i, j), (i+1, j), (i, j+1),
// (i+1, j+1) are inside the image: whether all four are above the cutoff (alpha > cutoff,
// or >= for Compare::GreaterEqual), and whether all four are not. Over the closed cell the
// bilinear patch is a convex combination of those four texels, so in such a cell it is on
// that side at every point, exactly (no rounding: texels are compared, nothing computed).
// A set of cells all on one side proves the same of every point they hold; a NaN texel (or
// cutoff) is on neither side. Two bit maps, one bit per cell, 64 cells a word, built per
// tile of 64 x 64 cells on first use and shared by the call's threads (once flags, as the
// pyramid): a call pays for the cells its triangles reach.
template <class T>
class CellSides {
 public:
  static constexpr uint32_t kLog = 6;  // 64 x 64 cells per tile, one word per tile row

  CellSides(const T* texels, uint32_t w, uint32_t h, double cutoff, bool greater_equal)
      : tex_(texels), w_(w), h_(h), C_(cutoff), ge_(greater_equal) {
    if (w < 2 || h < 2) return;  // no cell: every query says "cannot tell"
    words_ = ((w - 1) + 63) / 64;
    const size_t n = size_t(words_) * (h - 1);
    above_.reset(new uint64_t[n]);  // uninitialised: a page is touched when a tile on it is built
    below_.reset(new uint64_t[n]);
    tiles_.reset(new std::atomic<uint8_t>[size_t(words_) * (((h - 1) + 63) / 64)]());
  }

  // For cells [i0, i1] x [j0, j1]: 1 every one above, 0 every one not above, 2 neither, 3
  // when the range is not inside the cells of the image or wider than 64 cells (then nothing
  // is known from here).
  int side(int64_t i0, int64_t i1, int64_t j0, int64_t j1) const {
    if (!(i0 >= 0 && j0 >= 0 && i1 < int64_t(w_) - 1 && j1 < int64_t(h_) - 1 && i1 - i0 < 64 && i0 <= i1 && j0 <= j1))
      return 3;
    const uint32_t k0 = uint32_t(i0 >> kLog), k1 = uint32_t(i1 >> kLog);
    // the bits of [i0, i1] in words k0 (m0) and k1 (m1; k1 is k0 or k0 + 1)
    const uint64_t lo_bits = ~uint64_t(0) << (i0 & 63), hi_bits = ~uint64_t(0) >> (63 - (i1 & 63));
    const uint64_t m0 = k0 == k1 ? lo_bits & hi_bits : lo_bits, m1 = k0 == k1 ? 0 : hi_bits;
    bool all_above = true, all_below = true;
    for (int64_t j = j0; j <= j1; ++j) {
      if (j == j0 || (j & 63) == 0) {  // a new tile row: its (one or two) tiles built
        tile(k0, uint32_t(j >> kLog));
        if (k1 != k0) tile(k1, uint32_t(j >> kLog));
      }
      const size_t at = size_t(j) * words_ + k0;
      all_above &= (above_[at] & m0) == m0, all_below &= (below_[at] & m0) == m0;
      if (m1) all_above &= (above_[at + 1] & m1) == m1, all_below &= (below_[at + 1] & m1) == m1;
      if (!all_above && !all_below) return 2;
    }
    return all_above ? 1 : 0;
  }

 private:
  void tile(uint32_t tx, uint32_t ty) const {
    std::atomic<uint8_t>& state = tiles_[size_t(ty) * words_ + tx];
    if (state.load(std::memory_order_acquire) != 2) [[unlikely]]
      once(state, [&] { build(tx, ty); });
  }

  // Bit k: texel (x + k, y) above (`want` true) or not above (false); n <= 64 texels.
  uint64_t row_bits(uint32_t x, uint32_t y, uint32_t n, bool want) const {
    const T* p = tex_ + size_t(y) * w_ + x;
    uint64_t bits = 0;
    uint32_t k = 0;
#if defined(__SSE2__)
    if constexpr (std::is_same_v<T, uint8_t>) {
      // whole bytes against the cutoff: above <=> t >= first, the least byte above it
      const double first = ge_ ? std::ceil(C_) : std::floor(C_) + 1;
      if (first > 0 && first <= 255) {
        const __m128i bias = _mm_set1_epi8(char(0x80));
        const __m128i lim = _mm_set1_epi8(char(uint8_t(first - 1) ^ 0x80));  // t >= first <=> t > first - 1
        for (; k + 16 <= n; k += 16) {
          const __m128i v = _mm_xor_si128(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p + k)), bias);
          uint64_t m = uint32_t(_mm_movemask_epi8(_mm_cmpgt_epi8(v, lim)));  // signed compare of biased bytes
          if (!want) m = ~m & 0xFFFF;
          bits |= m << k;
        }
      }
    }
#endif
    for (; k < n; ++k) {
      const double v = double(p[k]);
      const bool above = ge_ ? v >= C_ : v > C_, below = ge_ ? v < C_ : v <= C_;
      bits |= uint64_t(want ? above : below) << k;
    }
    return bits;
  }

  // Cells [64 tx, 64 tx + 64) x [64 ty, 64 ty + 64) (clipped): from the texel rows' bits.
  void build(uint32_t tx, uint32_t ty) const {
    const uint32_t x = tx << kLog, y0 = ty << kLog;
    const uint32_t cells = std::min<uint32_t>(64, w_ - 1 - x), y1 = std::min<uint32_t>(y0 + 64, h_ - 1);
    const uint32_t texels = std::min<uint32_t>(64, w_ - x);  // texels x .. x + 63 in the word
    const bool extra = x + 64 < w_;                          // texel x + 64: the last cell's right taps
    const uint64_t valid = cells == 64 ? ~uint64_t(0) : (uint64_t(1) << cells) - 1;
    for (int want = 0; want < 2; ++want) {
      uint64_t* out = want ? above_.get() : below_.get();
      auto row = [&](uint32_t yy, uint64_t& b, uint64_t& pairs) {
        b = row_bits(x, yy, texels, want);
        const bool last = extra && row_bits(x + 64, yy, 1, want) != 0;
        pairs = b & ((b >> 1) | (uint64_t(last) << 63));  // bit k: texels k and k + 1
      };
      uint64_t b, top;
      row(y0, b, top);
      for (uint32_t yy = y0; yy < y1; ++yy) {
        uint64_t bottom;
        row(yy + 1, b, bottom);
        out[size_t(yy) * words_ + tx] = top & bottom & valid;
        top = bottom;
      }
    }
  }

  const T* tex_;
  uint32_t w_, h_;
  double C_;
  bool ge_;
  uint32_t words_ = 0;                             // words per cell row
  std::unique_ptr<uint64_t[]> above_, below_;      // per cell row, words_ each; written before publishing
  std::unique_ptr<std::atomic<uint8_t>[]> tiles_;  // per tile
};

// One image with its addressing and min/max pyramid, in the image's own units: UNORM8 as
// the byte values 0..255 with the cutoff (and border alpha) times 255, floats as they are.
// Both are exact in double (a float cutoff times 255 has at most 32 significant bits), so a
// value computed exactly compares with the cutoff exactly: no rounding of byte / 255.
class Texture {
 public:
  Texture(const Image& img, const BakeOptions& opt)
      : img_(img),
        ax_{opt.address_u, img.width},
        ay_{opt.address_v, img.height},
        scale_(img.alpha_u8 ? 255.0 : 1.0),
        border_(scale_ * double(opt.border_alpha)),
        cutoff_(scale_ * double(opt.cutoff)),
        max_abs_(img.alpha_u8 ? std::max(std::max(255.0, std::abs(border_)), std::abs(cutoff_)) : -1.0) {
    const bool ge = opt.compare == Compare::GreaterEqual;
    if (img.alpha_u8) {
      p8_ = std::make_unique<Pyramid<uint8_t>>(img.alpha_u8, img.width, img.height);
      c8_ = std::make_unique<CellSides<uint8_t>>(img.alpha_u8, img.width, img.height, cutoff_, ge);
    } else {
      pf_ = std::make_unique<Pyramid<float>>(img.alpha, img.width, img.height);
      cf_ = std::make_unique<CellSides<float>>(img.alpha, img.width, img.height, cutoff_, ge);
    }
  }

  uint32_t width() const { return img_.width; }
  uint32_t height() const { return img_.height; }
  double cutoff() const { return cutoff_; }  // in the texture's units
  double scale() const { return scale_; }    // units per alpha (255 or 1)
  // The largest magnitude of a texel, the border and the cutoff (UNORM8), or -1 (floats).
  double max_abs() const { return max_abs_; }

  const uint8_t* texels_u8() const { return img_.alpha_u8; }  // or null (float texels)
  const float* texels_f32() const { return img_.alpha; }

  // The texel at valid indices x, y.
  double at(size_t x, size_t y) const {
    const size_t i = y * img_.width + x;
    return img_.alpha_u8 ? double(img_.alpha_u8[i]) : double(img_.alpha[i]);
  }

  double texel(int64_t i, int64_t j) const {
    const int64_t x = ax_.map(i), y = ay_.map(j);
    if (x < 0 || y < 0) return border_;
    return at(size_t(x), size_t(y));
  }

  // CellSides::side over bilinear cells [i0, i1] x [j0, j1]: 1 all above the cutoff, 0 all
  // not above, 2 neither, 3 not known from the cell maps (outside the image, too wide).
  int cell_side(int64_t i0, int64_t i1, int64_t j0, int64_t j1) const {
    return c8_ ? c8_->side(i0, i1, j0, j1) : cf_->side(i0, i1, j0, j1);
  }

  // Min/max of a superset of the texels that integer coordinates [x0, x1] x [y0, y1] reach.
  void range(int64_t x0, int64_t x1, int64_t y0, int64_t y1, double& lo, double& hi) const {
    if (x0 >= 0 && y0 >= 0 && x1 < int64_t(img_.width) && y1 < int64_t(img_.height))  // no addressing
      return block_range(x0, x1, y0, y1, lo, hi);
    const Axis::Span sx = ax_.span(x0, x1), sy = ay_.span(y0, y1);
    if (sx.border || sy.border) lo = std::min(lo, border_), hi = std::max(hi, border_);
    for (int a = 0; a < sx.count; ++a)
      for (int b = 0; b < sy.count; ++b) block_range(sx.lo[a], sx.hi[a], sy.lo[b], sy.hi[b], lo, hi);
  }

 private:
  // Over valid texel indices: the pyramid level where the rectangle spans at most 2 x 2 cells.
  void block_range(int64_t x0, int64_t x1, int64_t y0, int64_t y1, double& lo, double& hi) const {
    const size_t levels = p8_ ? p8_->levels() : pf_->levels();
    uint32_t k = 0;
    while (k + 1 < levels && ((x1 >> k) - (x0 >> k) > 1 || (y1 >> k) - (y0 >> k) > 1)) ++k;
    if (p8_)
      p8_->range(k, x0 >> k, x1 >> k, y0 >> k, y1 >> k, lo, hi);
    else
      pf_->range(k, x0 >> k, x1 >> k, y0 >> k, y1 >> k, lo, hi);
  }

  Image img_;
  Axis ax_, ay_;
  double scale_, border_, cutoff_, max_abs_;
  std::unique_ptr<Pyramid<uint8_t>> p8_;
  std::unique_ptr<Pyramid<float>> pf_;
  std::unique_ptr<CellSides<uint8_t>> c8_;
  std::unique_ptr<CellSides<float>> cf_;
};

}  // namespace
}  // namespace microbake::omm
