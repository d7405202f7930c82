// Opacity micromap baker (see microbake/omm.h and ../shared/spec/opacity.md).
//
// Per distinct (UV triangle, level): a depth-first walk of the bird-curve hierarchy. A
// node whose texel footprint is uniform in the min/max pyramids fills its whole range of
// leaves (a subtree is a contiguous index range) with T or O; otherwise it splits, and at
// the target level the leaf is classified exactly from the alpha's minimum and maximum over
// the micro-triangle. So the work follows the contour: uniform regions end high up.
//
// Exact range over a closed triangle (texel space X = u * width, Y = v * height):
// - nearest: the texels of every cell [i, i+1] x [j, j+1] the triangle touches (separating
//   axis test; touching counts, which is the conservative side of a point on a cell edge);
// - bilinear: f(X, Y) interpolates texel centres (i + 1/2, j + 1/2). Inside one cell of the
//   centre grid f = a + b x + c y + d x y has no interior extremum, so over the triangle the
//   extremes lie at its corners, at centres inside it, at crossings of its edges with the
//   centre grid lines, or where f is stationary along an edge (a quadratic there). Along
//   grid lines f is linear, so their pieces inside the triangle need only their ends, which
//   are among those points.
// Addressing (wrap, mirror, clamp, border, mirror-once) maps integer texel indices per axis.

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <new>
#include <thread>
#include <unordered_map>
#include <vector>

#include "microbake/omm.h"
#include "microbake/pages.h"
#include "workers.h"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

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

// floor / ceil without a libm call (the baseline x86-64 target has no roundsd): exact for
// every double; the conversion handles |x| < 2^52, beyond which x is already whole.
inline double ffloor(double x) {
  if (!(std::abs(x) < 4503599627370496.0)) return std::floor(x);  // whole, infinite or NaN
  const double t = double(int64_t(x));
  return t > x ? t - 1 : t;
}
inline double fceil(double x) {
  if (!(std::abs(x) < 4503599627370496.0)) return std::ceil(x);
  const double t = double(int64_t(x));
  return t < x ? t + 1 : t;
}

// ---- exact signs (error-free transformations; IEEE doubles, round to nearest) ----------
struct Sum2 {
  double s, e;  // s + e == a + b exactly
};
Sum2 two_sum(double a, double b) {
  const double s = a + b, bb = s - a;
  return {s, (a - (s - bb)) + (b - bb)};
}
// r = a - b (or a + b, a * b); true when that is exact
bool exact_sub(double a, double b, double& r) {
  const Sum2 t = two_sum(a, -b);
  r = t.s;
  return t.e == 0;
}
bool exact_add(double a, double b, double& r) {
  const Sum2 t = two_sum(a, b);
  r = t.s;
  return t.e == 0;
}
bool exact_mul(double a, double b, double& r) {
  r = a * b;
  return std::fma(a, b, -r) == 0;
}

// The sign (-1, 0, 1) of the exact sum of n <= 16 doubles: Shewchuk's grow-expansion with
// zero elimination (components non-overlapping, increasing in magnitude; the last one has
// the sign of the sum).
int sum_sign(const double* t, int n) {
  double e[16];
  int m = 0;
  for (int k = 0; k < n; ++k) {
    double q = t[k];
    int w = 0;
    for (int i = 0; i < m; ++i) {
      const Sum2 r = two_sum(q, e[i]);
      q = r.s;
      if (r.e != 0) e[w++] = r.e;
    }
    if (q != 0) e[w++] = q;
    m = w;
  }
  return m == 0 ? 0 : e[m - 1] > 0 ? 1 : -1;
}

// The exact sign of f(x, y) - C for the bilinear patch of taps q (q0 at (0, 0), q1 (1, 0),
// q2 (0, 1), q3 (1, 1)) at cell coordinates x, y: f = q0 + (q1 - q0) x + (q2 - q0) y +
// (q0 - q1 - q2 + q3) x y. 2 when a coefficient is not exact in double (float taps of very
// different magnitudes; never for UNORM8, whose taps are small integers).
int bilinear_sign(const double q[4], double x, double y, double C) {
  double kb, kc, k1, k2, kd;
  if (!exact_sub(q[1], q[0], kb) || !exact_sub(q[2], q[0], kc) || !exact_sub(q[0], q[1], k1) ||
      !exact_sub(k1, q[2], k2) || !exact_add(k2, q[3], kd))
    return 2;
  double t[12];
  int n = 0;
  t[n++] = q[0];
  t[n++] = -C;
  auto prod = [&](double a, double b) {
    const double p = a * b;
    t[n++] = p;
    t[n++] = std::fma(a, b, -p);
  };
  prod(kb, x);
  prod(kc, y);
  const double p = kd * x, pe = std::fma(kd, x, -p);  // kd x = p + pe exactly
  prod(p, y);
  prod(pe, y);
  return sum_sign(t, n);
}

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
    if (img.alpha_u8)
      p8_ = std::make_unique<Pyramid<uint8_t>>(img.alpha_u8, img.width, img.height);
    else
      pf_ = std::make_unique<Pyramid<float>>(img.alpha, img.width, img.height);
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
};

struct P2 {  // texel space
  double x, y;
};

struct UV {
  double u, v;
};

// The alpha's extremes over a closed triangle, in texture units. `ambiguous`: a candidate
// extreme lay so close to the cutoff that its side could not be decided exactly (the
// triangle is then unknown, which is always sound).
struct Acc {
  double lo = INFINITY, hi = -INFINITY;
  bool ambiguous = false;
  void take(double v) { lo = std::min(lo, v), hi = std::max(hi, v); }
};

// Exact min/max of the alpha over the closed triangle a, b, c (texel space) for one texture.
//
// Texel values (and so nearest filtering, centres, pyramid bounds) are exact. A value of the
// bilinear surface computed in double may be off by rounding; one that is farther from the
// cutoff than a generous bound of that error (band()) is on the side it appears to be on.
// Nearer than that, the candidate point is recomputed with error-free arithmetic (corners;
// crossings with centre lines when the crossing is representable) and the sign of f - C is
// taken exactly: a tie counts as equal to the cutoff. Where that is impossible (stationary
// points, inexact crossings), the triangle is marked ambiguous.
//
// With `stop_mixed`, the search ends as soon as the range is known to straddle the cutoff
// (for `compare`): what the baker needs. alpha_ranges() takes every candidate.
class Exact {
 public:
  Exact(const Texture& t, Filter f, Compare compare, bool stop_mixed)
      : t_(t), filter_(f), compare_(compare), stop_mixed_(stop_mixed), C_(t.cutoff()) {}

  // a, b, c: the texel-space points of UV corners uv[0..2].
  void range(P2 a, P2 b, P2 c, const UV* uv, Acc& acc) {
    uv_ = uv;
    if (filter_ == Filter::Nearest)
      nearest(a, b, c, acc);
    else
      bilinear(a, b, c, acc);
  }

  // The range already has values on both sides of the cutoff (or an undecidable one).
  bool mixed(const Acc& acc) const {
    if (acc.ambiguous) return true;
    return compare_ == Compare::Greater ? acc.lo <= C_ && acc.hi > C_ : acc.lo < C_ && acc.hi >= C_;
  }

  // Which side of the cutoff (for `compare`) every texel that can influence the sampled
  // alpha over the closed triangle is on: 1 above, 0 not above, 2 both. Bilinear: texel
  // (i, j) has weight > 0 only in the open square (i - 1/2, i + 3/2) x (j - 1/2, j + 3/2);
  // nearest: its cell [i, i+1] x [j, j+1]. The alpha is a convex combination of those
  // texels, so one side for all of them is one side for the triangle (the converse does not
  // hold: then exact range() decides). Walks the pyramid over the triangle's footprint:
  // blocks on one side end at once, mixed blocks split, so the cost follows the texels'
  // own contour near the triangle, not the footprint's area. Squares are tested closed and
  // padded, a superset of the texels that matter.
  int cover(P2 a, P2 b, P2 c) const {
    const bool lin = filter_ == Filter::Linear;
    const double x0 = std::min({a.x, b.x, c.x}), x1 = std::max({a.x, b.x, c.x});
    const double y0 = std::min({a.y, b.y, c.y}), y1 = std::max({a.y, b.y, c.y});
    const double pad = 1e-9 * (1.0 + std::max({std::abs(x0), std::abs(x1), std::abs(y0), std::abs(y1)}));
    const double grow = lin ? 0.5 : 0.0;  // texel i influences [i - grow, i + 1 + grow]
    // texels that can matter: i - grow <= x1 and i + 1 + grow >= x0
    const int64_t i0 = int64_t(ffloor(x0 - 1 - grow - pad)), i1 = int64_t(fceil(x1 + grow + pad));
    const int64_t j0 = int64_t(ffloor(y0 - 1 - grow - pad)), j1 = int64_t(fceil(y1 + grow + pad));
    uint32_t k = 0;  // blocks of 2^k texels, at most 4 per axis to start with
    while (((i1 >> k) - (i0 >> k) > 3 || (j1 >> k) - (j0 >> k) > 3) && k < 40) ++k;
    const P2 v[3] = {a, b, c};
    double n[3][2], lo_t[3], hi_t[3];  // edge normals and the triangle's extent along them
    for (int e = 0; e < 3; ++e) {
      const P2 p = v[e], q = v[(e + 1) % 3];
      n[e][0] = -(q.y - p.y), n[e][1] = q.x - p.x;
      lo_t[e] = INFINITY, hi_t[e] = -INFINITY;
      for (const P2& w : v) {
        const double d = n[e][0] * w.x + n[e][1] * w.y;
        lo_t[e] = std::min(lo_t[e], d), hi_t[e] = std::max(hi_t[e], d);
      }
    }
    auto touches = [&](double rx0, double rx1, double ry0, double ry1) {
      rx0 -= pad, rx1 += pad, ry0 -= pad, ry1 += pad;
      if (rx1 < x0 || rx0 > x1 || ry1 < y0 || ry0 > y1) return false;
      for (int e = 0; e < 3; ++e) {
        if (n[e][0] == 0 && n[e][1] == 0) continue;
        const double dx0 = n[e][0] * rx0, dx1 = n[e][0] * rx1, dy0 = n[e][1] * ry0, dy1 = n[e][1] * ry1;
        const double bmin = std::min(dx0, dx1) + std::min(dy0, dy1), bmax = std::max(dx0, dx1) + std::max(dy0, dy1);
        const double slack = 1e-12 * (std::abs(bmin) + std::abs(bmax) + std::abs(lo_t[e]) + std::abs(hi_t[e]));
        if (bmax + slack < lo_t[e] || hi_t[e] < bmin - slack) return false;
      }
      return true;
    };
    int seen = 0;  // bit 0: a texel above, bit 1: one not above
    auto above = [&](double x) { return compare_ == Compare::Greater ? x > C_ : x >= C_; };
    auto visit = [&](auto&& self, uint32_t kk, int64_t bx, int64_t by) -> void {
      const int64_t s = int64_t(1) << kk;
      const int64_t tx0 = std::max(bx * s, i0), tx1 = std::min(bx * s + s - 1, i1);
      const int64_t ty0 = std::max(by * s, j0), ty1 = std::min(by * s + s - 1, j1);
      if (tx0 > tx1 || ty0 > ty1) return;
      if (!touches(double(tx0) - grow, double(tx1) + 1 + grow, double(ty0) - grow, double(ty1) + 1 + grow)) return;
      double lo = INFINITY, hi = -INFINITY;
      t_.range(tx0, tx1, ty0, ty1, lo, hi);
      const bool alo = above(lo), ahi = above(hi);
      if (alo == ahi || kk == 0) {
        seen |= (ahi ? 1 : 0) | (alo ? 0 : 2);
        return;
      }
      for (int64_t cy = 2 * by; cy <= 2 * by + 1 && seen != 3; ++cy)
        for (int64_t cx = 2 * bx; cx <= 2 * bx + 1 && seen != 3; ++cx) self(self, kk - 1, cx, cy);
    };
    for (int64_t by = j0 >> k; by <= (j1 >> k) && seen != 3; ++by)
      for (int64_t bx = i0 >> k; bx <= (i1 >> k) && seen != 3; ++bx) visit(visit, k, bx, by);
    return seen == 1 ? 1 : seen == 2 ? 0 : 2;  // (seen 0: no texel at all - cannot happen)
  }

  // A cheap superset bound of the bilinear alpha over the closed triangle, when it touches at
  // most kBoxCells cells of the centre grid. Per row of cells (between centre lines Y = j +
  // 1/2), a padded superset [xl, xr] of the triangle's x range in that row (its corners there
  // and its edges' crossings of the row's lines), split at the centre lines, is a set of
  // axis-aligned rectangles each inside one cell, where f = q0 + b x + c y + d x y has its
  // extremes at the rectangle's corners (f is linear along each side). Those corners are xl,
  // xr and the centre lines between, on the row's two lines: along a centre line f is the
  // texels' linear interpolation in y, and in between the interpolation of those in x. A
  // value counts only when it is farther from the cutoff than its rounding (band()), so its
  // side is exact; false (acc untouched) when the triangle is larger or a value is that close
  // - then range() decides. So this proves uniform only what is uniform, and never makes a
  // state unknown that range() would prove.
  static constexpr int kBoxCells = 144;
  bool box(P2 a, P2 b, P2 c, Acc& acc) const {
    const double x0 = std::min(std::min(a.x, b.x), c.x), x1 = std::max(std::max(a.x, b.x), c.x);
    const double y0 = std::min(std::min(a.y, b.y), c.y), y1 = std::max(std::max(a.y, b.y), c.y);
    const double i0 = ffloor(x0 - 0.5), i1 = ffloor(x1 - 0.5), j0 = ffloor(y0 - 0.5), j1 = ffloor(y1 - 0.5);
    if (!((i1 - i0 + 1) * (j1 - j0 + 1) <= kBoxCells)) return false;  // (and NaN)
    const int ny = int(j1 - j0) + 1;
    const double mag = std::abs(x0) + std::abs(x1) + std::abs(y0) + std::abs(y1);
    const double pad = 1e-9 * (1.0 + mag);
    const P2 v[3] = {a, b, c};
    double slope[3] = {0, 0, 0};
    if (ny > 1)
      for (int e = 0; e < 3; ++e) {
        const P2 p = v[e], q = v[e == 2 ? 0 : e + 1];
        if (p.y != q.y) slope[e] = (q.x - p.x) / (q.y - p.y);
      }
    // the triangle's x extent on line Y = j0 + k + 1/2 (0 < k < ny)
    auto line = [&](int k, double& l, double& r) {
      const double Y = j0 + k + 0.5;
      l = INFINITY, r = -INFINITY;
      for (int e = 0; e < 3; ++e) {
        const P2 p = v[e], q = v[e == 2 ? 0 : e + 1];
        if ((Y > p.y) != (Y > q.y)) {
          const double X = p.x + (Y - p.y) * slope[e];
          l = std::min(l, X), r = std::max(r, X);
        }
      }
    };
    const uint8_t* const u8 = t_.texels_u8();
    const float* const f32 = t_.texels_f32();
    const size_t w = t_.width();
    double lo = INFINITY, hi = -INFINITY, big = u8 ? t_.max_abs() : std::abs(C_);
    double tl = INFINITY, tr = -INFINITY;  // the row's top line (none in the first row)
    for (int r = 0; r < ny; ++r) {
      const double cj = j0 + r;
      const double ya = r == 0 ? y0 : cj + 0.5, yb = r == ny - 1 ? y1 : cj + 1.5;
      double bl = INFINITY, br = -INFINITY;  // its bottom line (none in the last row)
      if (r + 1 < ny) line(r + 1, bl, br);
      double xl = std::min(tl, bl), xr = std::max(tr, br);
      for (const P2& p : v)
        if (p.y >= ya && p.y <= yb) xl = std::min(xl, p.x), xr = std::max(xr, p.x);
      tl = bl, tr = br;
      if (!(xl <= xr)) return false;  // (cannot happen: every row holds a part of the triangle)
      xl = std::max(x0, xl - pad), xr = std::min(x1, xr + pad);
      const double ka = ffloor(xl - 0.5), kb = ffloor(xr - 0.5);
      const double ry0 = ya - (cj + 0.5), ry1 = yb - (cj + 0.5);
      const int n = int(kb - ka) + 2;  // columns ka .. kb + 1
      const int64_t jj = int64_t(cj), ia = int64_t(ka);
      const bool inside = ia >= 0 && jj >= 0 && ia + n <= int64_t(w) && jj + 1 < int64_t(t_.height());
      auto column = [&](int m, double& g0, double& g1) {
        double t0, t1;
        if (inside && u8) {
          const uint8_t* p = u8 + size_t(jj) * w + size_t(ia + m);
          t0 = p[0], t1 = p[w];
        } else if (inside) {
          const float* p = f32 + size_t(jj) * w + size_t(ia + m);
          t0 = p[0], t1 = p[w];
          big = std::max(big, std::max(std::abs(t0), std::abs(t1)));
        } else {
          t0 = t_.texel(ia + m, jj), t1 = t_.texel(ia + m, jj + 1);
          if (!u8) big = std::max(big, std::max(std::abs(t0), std::abs(t1)));
        }
        g0 = t0 + (t1 - t0) * ry0, g1 = t0 + (t1 - t0) * ry1;
      };
      // f at the row's corners xl, xr, and along the centre lines between
      double a0, a1, b0, b1;
      column(0, a0, a1);
      column(1, b0, b1);
      const double fl = xl - (ka + 0.5);
      double rl = std::min(a0 + (b0 - a0) * fl, a1 + (b1 - a1) * fl);
      double rh = std::max(a0 + (b0 - a0) * fl, a1 + (b1 - a1) * fl);
      for (int m = 2; m < n; ++m) {
        rl = std::min(rl, std::min(b0, b1)), rh = std::max(rh, std::max(b0, b1));
        a0 = b0, a1 = b1;
        column(m, b0, b1);
      }
      const double fr = xr - (kb + 0.5);
      const double e0 = a0 + (b0 - a0) * fr, e1 = a1 + (b1 - a1) * fr;
      rl = std::min(rl, std::min(e0, e1)), rh = std::max(rh, std::max(e0, e1));
      lo = std::min(lo, rl), hi = std::max(hi, rh);
      if (lo < C_ && hi > C_) return false;  // both sides: range() decides
    }
    const double bnd = 1e-11 * big * (1.0 + mag);
    if (!(std::abs(lo - C_) > bnd) || !(std::abs(hi - C_) > bnd)) return false;
    acc.take(lo);
    acc.take(hi);
    return true;
  }

  // The sign of (alpha - cutoff) at one point (nearest: the texel floor() picks): -1, 0, 1,
  // or 2 when it cannot be decided exactly.
  int side(P2 p, UV uv) const {
    if (filter_ == Filter::Nearest) {
      const double v = t_.texel(int64_t(ffloor(p.x)), int64_t(ffloor(p.y)));
      return v > C_ ? 1 : v < C_ ? -1 : 0;
    }
    const double x = p.x - 0.5, y = p.y - 0.5;
    const double fx0 = ffloor(x), fy0 = ffloor(y);
    double q[4];
    quad(int64_t(fx0), int64_t(fy0), q);
    const double fx = x - fx0, fy = y - fy0;
    const double v = (q[0] * (1 - fx) + q[1] * fx) * (1 - fy) + (q[2] * (1 - fx) + q[3] * fx) * fy;
    if (!(std::abs(v - C_) <= band(q, std::abs(p.x) + std::abs(p.y)))) return v > C_ ? 1 : -1;
    return exact(p, uv) ? sign_at(q, int64_t(fx0), int64_t(fy0), p.x, p.y) : 2;
  }

 private:
  bool done(const Acc& acc) const { return stop_mixed_ && mixed(acc); }

  // p is exactly UV point uv times the image size (u * width rounded to nothing).
  bool exact(P2 p, UV uv) const {
    return std::fma(uv.u, double(t_.width()), -p.x) == 0 && std::fma(uv.v, double(t_.height()), -p.y) == 0;
  }
  bool exact_corner(P2 p, int corner) const { return uv_ && exact(p, uv_[corner]); }

  // The four texels of centre-grid cell (i, j): (i, j), (i+1, j), (i, j+1), (i+1, j+1).
  [[gnu::always_inline]] void quad(int64_t i, int64_t j, double q[4]) const {
    if (i >= 0 && j >= 0 && i + 1 < int64_t(t_.width()) && j + 1 < int64_t(t_.height())) {  // no addressing
      q[0] = t_.at(size_t(i), size_t(j)), q[1] = t_.at(size_t(i) + 1, size_t(j));
      q[2] = t_.at(size_t(i), size_t(j) + 1), q[3] = t_.at(size_t(i) + 1, size_t(j) + 1);
      return;
    }
    q[0] = t_.texel(i, j), q[1] = t_.texel(i + 1, j), q[2] = t_.texel(i, j + 1), q[3] = t_.texel(i + 1, j + 1);
  }

  // A bound, far above the rounding of a bilinear value over taps q at coordinates of
  // magnitude `mag` (evaluation: a few ulps of the largest tap; position: a few ulps of the
  // coordinates times the slope, at most twice the largest tap per texel).
  double band(const double q[4], double mag) const {
    double s = t_.max_abs();
    if (s < 0)  // float taps: this quad's
      s = std::max(std::max(std::max(std::abs(q[0]), std::abs(q[1])), std::max(std::abs(q[2]), std::abs(q[3]))),
                   std::abs(C_));
    return 1e-11 * s * (1.0 + mag);
  }

  // The exact sign of f - C at texel-space point (X, Y) of centre-grid cell (i, j) with taps q,
  // or 2 when the cell coordinates are not exact or the point is outside the closed cell.
  int sign_at(const double q[4], int64_t i, int64_t j, double X, double Y) const {
    double x, y;
    if (!exact_sub(X, double(i) + 0.5, x) || !exact_sub(Y, double(j) + 0.5, y)) return 2;
    if (!(x >= 0 && x <= 1 && y >= 0 && y <= 1)) return 2;
    return bilinear_sign(q, x, y, C_);
  }

  // Takes candidate value v (band bnd, see band()); near the cutoff,
  // `where()` gives the exact sign of f - C there (or 2).
  template <class Where>
  void cand(double v, double bnd, Acc& acc, Where&& where) const {
    if (!(std::abs(v - C_) <= bnd)) return acc.take(v);
    const int s = where();
    if (s == 2) {
      acc.ambiguous = true;
      return acc.take(v);
    }
    if (s == 0) return acc.take(C_);
    acc.take(s > 0 ? std::max(v, std::nextafter(C_, INFINITY)) : std::min(v, std::nextafter(C_, -INFINITY)));
  }

  // A point where an edge p -> q meets a centre line X = k + 1/2 (axis 0) or Y = k + 1/2
  // (axis 1), or an end (axis 2: p, 3: q).
  struct Cut {
    double t;
    int axis;
    bool operator<(const Cut& o) const { return t < o.t; }
  };

  // The exact sign of f - C at cut c of edge p -> q (corners ip, iq) in cell (i, j), or 2.
  int cut_sign(const Cut& c, P2 p, P2 q, int ip, int iq, const double tq[4], int64_t i, int64_t j) const {
    if (c.axis >= 2) {
      const P2& e = c.axis == 2 ? p : q;
      return exact_corner(e, c.axis == 2 ? ip : iq) ? sign_at(tq, i, j, e.x, e.y) : 2;
    }
    if (!exact_corner(p, ip) || !exact_corner(q, iq)) return 2;
    // the crossing's other coordinate, if representable: from + t (to - from), t = (k - at) / d
    const double pa = c.axis == 0 ? p.x : p.y, qa = c.axis == 0 ? q.x : q.y;
    const double pb = c.axis == 0 ? p.y : p.x, qb = c.axis == 0 ? q.y : q.x;
    const double k = ffloor(pa + c.t * (qa - pa)) + 0.5;  // within rounding of k + 1/2
    double num, d, db, prod, other;
    if (!exact_sub(k, pa, num) || !exact_sub(qa, pa, d) || d == 0) return 2;
    const double t = num / d;
    if (std::fma(t, d, -num) != 0) return 2;
    if (!exact_sub(qb, pb, db) || !exact_mul(t, db, prod) || !exact_add(pb, prod, other)) return 2;
    return c.axis == 0 ? sign_at(tq, i, j, k, other) : sign_at(tq, i, j, other, k);
  }

  // Along segment p -> q: the ends, the crossings of the centre grid lines and the
  // stationary point of each piece.
  void edge(P2 p, P2 q, int ip, int iq, Acc& acc) const {
    const double dx = q.x - p.x, dy = q.y - p.y;
    const double mag = std::abs(p.x) + std::abs(p.y) + std::abs(q.x) + std::abs(q.y);
    const double lines = std::abs(dx) + std::abs(dy) + 2;  // at least the centre lines crossed
    if (!(lines < 4000)) {  // a very long edge: fall back to every texel the segment can reach
      bbox_texels(std::min(p.x, q.x), std::max(p.x, q.x), std::min(p.y, q.y), std::max(p.y, q.y), acc);
      return;
    }
    constexpr int kOnStack = 128;
    Cut on_stack[kOnStack];
    std::unique_ptr<Cut[]> on_heap;
    Cut* ts = on_stack;
    if (lines + 2 > kOnStack) {  // (the same bound sizes the merge buffer)
      on_heap.reset(new Cut[size_t(lines) + 2]);
      ts = on_heap.get();
    }
    // the crossings of each axis in increasing t, then the two runs merged
    int n = 0;
    ts[n++] = {0.0, 2};
    auto crossings = [&](double from, double d, int axis) {  // t where from + t d = k + 1/2
      if (d == 0) return;
      const double a = std::min(from, from + d), b = std::max(from, from + d);
      const int start = n;
      for (double k = fceil(a - 0.5); k + 0.5 <= b; k += 1.0) {
        const double t = (k + 0.5 - from) / d;
        if (t > 0 && t < 1) ts[n++] = {t, axis};
      }
      if (d < 0) std::reverse(ts + start, ts + n);  // k ascending is t descending
    };
    crossings(p.x, dx, 0);
    const int mid = n;
    crossings(p.y, dy, 1);
    if (mid > 1 && n > mid) {
      Cut merged_on_stack[kOnStack];
      std::unique_ptr<Cut[]> merged_on_heap;
      Cut* merged = merged_on_stack;
      if (n > kOnStack) {
        merged_on_heap.reset(new Cut[size_t(n)]);
        merged = merged_on_heap.get();
      }
      std::merge(ts + 1, ts + mid, ts + mid, ts + n, merged + 1);
      std::copy(merged + 1, merged + n, ts + 1);
    }
    ts[n++] = {1.0, 3};
    // Each piece lies in one cell (the one holding its midpoint), where f = q0 + b x + c y +
    // d x y in cell coordinates: quadratic along the piece, evaluated at its ends and at its
    // stationary point. A piece starts where the one before ended (f is continuous across
    // cells): only the first start is evaluated.
    bool first = true;
    for (int k = 0; k + 1 < n; ++k) {
      const double t0 = ts[k].t, t1 = ts[k + 1].t;
      if (t1 <= t0) continue;
      const double tm = 0.5 * (t0 + t1);
      const double ci = ffloor(p.x + tm * dx - 0.5), cj = ffloor(p.y + tm * dy - 0.5);
      double tq[4];
      const int64_t ii = int64_t(ci), jj = int64_t(cj);
      quad(ii, jj, tq);
      const double kb = tq[1] - tq[0], kc = tq[2] - tq[0], kd = tq[0] - tq[1] - tq[2] + tq[3];
      const double ox = p.x - ci - 0.5, oy = p.y - cj - 0.5;  // p in cell coordinates
      auto at = [&](double t) {
        const double x = ox + t * dx, y = oy + t * dy;
        return tq[0] + kb * x + kc * y + kd * x * y;
      };
      const double bnd = band(tq, mag);
      if (first) cand(at(t0), bnd, acc, [&] { return cut_sign(ts[k], p, q, ip, iq, tq, ii, jj); });
      first = false;
      cand(at(t1), bnd, acc, [&] { return cut_sign(ts[k + 1], p, q, ip, iq, tq, ii, jj); });
      const double gamma = kd * dx * dy, beta = kb * dx + kc * dy + kd * (ox * dy + oy * dx);  // in t
      if (gamma != 0) {
        const double t = -beta / (2 * gamma);
        if (t > t0 && t < t1)
          cand(at(t), bnd, acc, [] { return 2; });
        else if (t > t0 - 1e-9 && t < t1 + 1e-9 && std::abs(at(t) - C_) <= bnd)
          acc.ambiguous = true;  // a stationary point on the cutoff at a piece's end
      }
    }
  }

  // Every texel a bilinear footprint over the box can reach (a superset, for degenerate
  // extremes only).
  void bbox_texels(double x0, double x1, double y0, double y1, Acc& acc) const {
    double l = INFINITY, h = -INFINITY;
    t_.range(int64_t(ffloor(x0 - 0.5)), int64_t(ffloor(x1 - 0.5)) + 1, int64_t(ffloor(y0 - 0.5)),
             int64_t(ffloor(y1 - 0.5)) + 1, l, h);
    acc.take(l);
    acc.take(h);
  }

  // The triangle inside one cell of the centre grid: f = t00 + b x + c y + d x y there, with
  // its extremes at the corners or at an edge's stationary point.
  bool one_cell(P2 a, P2 b, P2 c, Acc& acc) const {
    const double i = ffloor(a.x - 0.5), j = ffloor(a.y - 0.5);
    if (ffloor(b.x - 0.5) != i || ffloor(c.x - 0.5) != i || ffloor(b.y - 0.5) != j || ffloor(c.y - 0.5) != j)
      return false;
    const int64_t ii = int64_t(i), jj = int64_t(j);
    double q[4];
    quad(ii, jj, q);
    const double kb = q[1] - q[0], kc = q[2] - q[0], kd = q[0] - q[1] - q[2] + q[3];
    auto at = [&](double x, double y) { return q[0] + kb * x + kc * y + kd * x * y; };
    const double ox = i + 0.5, oy = j + 0.5;
    const P2 w[3] = {a, b, c};
    const P2 v[3] = {{a.x - ox, a.y - oy}, {b.x - ox, b.y - oy}, {c.x - ox, c.y - oy}};
    const double bnd =
        band(q, std::abs(a.x) + std::abs(a.y) + std::abs(b.x) + std::abs(b.y) + std::abs(c.x) + std::abs(c.y));
    for (int e = 0; e < 3; ++e) {
      const P2 p = v[e], q2 = v[(e + 1) % 3];
      cand(at(p.x, p.y), bnd, acc, [&] { return exact_corner(w[e], e) ? sign_at(q, ii, jj, w[e].x, w[e].y) : 2; });
      const double dx = q2.x - p.x, dy = q2.y - p.y;
      const double gamma = kd * dx * dy, beta = kb * dx + kc * dy + kd * (p.x * dy + p.y * dx);
      if (gamma != 0) {
        const double t = -beta / (2 * gamma);
        if (t > 0 && t < 1)
          cand(at(p.x + t * dx, p.y + t * dy), bnd, acc, [] { return 2; });
        else if (t > -1e-9 && t < 1 + 1e-9 && std::abs(at(p.x + t * dx, p.y + t * dy) - C_) <= bnd)
          acc.ambiguous = true;
      }
    }
    return true;
  }

  void bilinear(P2 a, P2 b, P2 c, Acc& acc) const {
    if (one_cell(a, b, c, acc)) return;
    // the texel centres inside first: exact values, cheap, and where a mixed triangle
    // usually shows both sides
    edge(a, b, 0, 1, acc);
    if (done(acc)) return;
    edge(b, c, 1, 2, acc);
    if (done(acc)) return;
    edge(c, a, 2, 0, acc);
    if (done(acc)) return;
    centres(a, b, c, acc);
  }

  // The texel centres inside the closed triangle (a superset of the pyramid for huge ones).
  void centres(P2 a, P2 b, P2 c, Acc& acc) const {
    const double area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
    if (area == 0) return;
    const double y0 = std::min({a.y, b.y, c.y}), y1 = std::max({a.y, b.y, c.y});
    const double x0 = std::min({a.x, b.x, c.x}), x1 = std::max({a.x, b.x, c.x});
    if ((x1 - x0) * (y1 - y0) > 4.0e6) {  // huge: the pyramid bound of the box
      bbox_texels(x0, x1, y0, y1, acc);
      return;
    }
    const double s = area > 0 ? 1.0 : -1.0;
    for (double cy = fceil(y0 - 0.5) + 0.5; cy <= y1; cy += 1.0) {
      // the row's x range inside the triangle, from the three edge half-planes
      double xl = x0, xr = x1;
      bool empty = false;
      auto clip = [&](P2 p, P2 q) {
        // s * cross(q - p, (X, cy) - p) >= 0  <=>  A X >= B
        const double A = -s * (q.y - p.y), B = -s * ((q.x - p.x) * (cy - p.y)) + A * p.x;
        if (A > 0)
          xl = std::max(xl, B / A);
        else if (A < 0)
          xr = std::min(xr, B / A);
        else if (-s * (q.x - p.x) * (cy - p.y) > 0)  // horizontal edge: the row is outside
          empty = true;
      };
      clip(a, b);
      clip(b, c);
      clip(c, a);
      if (empty || xl > xr) continue;
      const int64_t jrow = int64_t(cy - 0.5);
      for (double cx = fceil(xl - 0.5) + 0.5; cx <= xr; cx += 1.0) acc.take(t_.texel(int64_t(cx - 0.5), jrow));
      if (done(acc)) return;
    }
  }

  // Closed triangle vs closed cell [i, i+1] x [j, j+1] (separating axes).
  static bool touches(P2 a, P2 b, P2 c, double i, double j) {
    const P2 v[3] = {a, b, c};
    for (int e = 0; e < 3; ++e) {
      const P2 p = v[e], q = v[(e + 1) % 3];
      const double nx = -(q.y - p.y), ny = q.x - p.x;
      if (nx == 0 && ny == 0) continue;
      double tmin = INFINITY, tmax = -INFINITY;
      for (const P2& w : v) {
        const double d = nx * w.x + ny * w.y;
        tmin = std::min(tmin, d), tmax = std::max(tmax, d);
      }
      double bmin = INFINITY, bmax = -INFINITY;
      for (int k = 0; k < 4; ++k) {
        const double d = nx * (i + (k & 1)) + ny * (j + (k >> 1));
        bmin = std::min(bmin, d), bmax = std::max(bmax, d);
      }
      if (tmax < bmin || bmax < tmin) return false;
    }
    return true;
  }

  void nearest(P2 a, P2 b, P2 c, Acc& acc) const {
    const double x0 = std::min({a.x, b.x, c.x}), x1 = std::max({a.x, b.x, c.x});
    const double y0 = std::min({a.y, b.y, c.y}), y1 = std::max({a.y, b.y, c.y});
    if (ffloor(x0) == ffloor(x1) && ffloor(y0) == ffloor(y1) && x0 != ffloor(x0) &&
        y0 != ffloor(y0)) {  // inside one open cell
      acc.take(t_.texel(int64_t(ffloor(x0)), int64_t(ffloor(y0))));
      return;
    }
    // cells touching the box; a coordinate on a cell edge touches both cells
    const int64_t i0 = int64_t(fceil(x0) - 1), i1 = int64_t(ffloor(x1));
    const int64_t j0 = int64_t(fceil(y0) - 1), j1 = int64_t(ffloor(y1));
    if ((i1 - i0 + 1) * (j1 - j0 + 1) > 4000000) {
      double l = INFINITY, h = -INFINITY;
      t_.range(i0, i1, j0, j1, l, h);
      acc.take(l);
      acc.take(h);
      return;
    }
    for (int64_t j = j0; j <= j1; ++j) {
      for (int64_t i = i0; i <= i1; ++i)
        if (touches(a, b, c, double(i), double(j))) acc.take(t_.texel(i, j));
      if (done(acc)) return;
    }
  }

  const Texture& t_;
  Filter filter_;
  Compare compare_;
  bool stop_mixed_;
  double C_;
  const UV* uv_ = nullptr;  // the UV corners of the triangle range() is working on
};

P2 texel_point(UV p, const Texture& t) {
  return {p.u * t.width(), p.v * t.height()};
}

class TriangleBaker {
 public:
  TriangleBaker(const std::vector<Texture>& textures, const BakeOptions& opt) : tex_(textures), opt_(opt) {
    for (const Texture& t : textures) exact_.emplace_back(t, opt.filter, opt.compare, true);
  }

  // Bakes the level-L states of subtree `index` at `depth` (depth < L, or 0) of the triangle
  // with corners c into its leaves' bytes of `block` (4-state packing, 2 bits per state),
  // which must be zero.
  void bake(const UV c[3], uint32_t level, uint32_t depth, uint64_t index, uint8_t* block, uint64_t counts[4]) {
    level_ = level;
    block_ = block;
    counts_ = counts;
    UV a = c[0], b = c[1], cc = c[2];
    for (uint32_t d = depth; d-- > 0;) {  // the subtree's corners, digit by digit from the top
      const UV ab{0.5 * (a.u + b.u), 0.5 * (a.v + b.v)}, bc{0.5 * (b.u + cc.u), 0.5 * (b.v + cc.v)},
          ac{0.5 * (a.u + cc.u), 0.5 * (a.v + cc.v)};
      switch ((index >> (2 * d)) & 3) {
        case 0: b = ab, cc = ac; break;
        case 1: a = ac, b = bc, cc = ab; break;
        case 2: a = ab, cc = bc; break;
        default: a = bc, b = ac; break;
      }
    }
    node(point(a), point(b), point(cc), depth, index);
  }

 private:
  // A corner and the sides its samples fall on over the images: bit 0 opaque, bit 1
  // transparent (3: the images disagree, or a sample too close to the cutoff to tell).
  struct Pt {
    UV uv;
    uint32_t side;
  };

  // The side of alpha - cutoff with sign s (-1, 0, 1): true = opaque.
  bool opaque_sign(int s) const {
    const bool above = opt_.compare == Compare::Greater ? s > 0 : s >= 0;
    return above == opt_.opaque_above;
  }
  // The side of a value v in texture units against that texture's cutoff C.
  bool opaque(double v, double C) const { return opaque_sign(v > C ? 1 : v < C ? -1 : 0); }

  Pt point(UV p) const {
    uint32_t side = 0;
    for (size_t m = 0; m < tex_.size(); ++m) {
      const int s = exact_[m].side(texel_point(p, tex_[m]), p);
      side |= s == 2 ? 3u : opaque_sign(s) ? 1u : 2u;
    }
    return {p, side};
  }

  // The state implied by a range in one texture: T, O, or 2 for mixed.
  int classify(double lo, double hi, double C) const {
    const bool olo = opaque(lo, C), ohi = opaque(hi, C);  // opaque() is monotone in the value
    if (olo != ohi) return 2;
    return olo ? 1 : 0;
  }
  // Every texture must give the same state.
  static int combine(int s, int t) { return s < 0 ? t : s == t ? s : 2; }

  // The state a superset bound of the alpha over the triangle's footprint proves in one
  // texture; also reports the footprint's size in texels.
  int bound(UV a, UV b, UV c, const Texture& t, double& extent) const {
    const P2 pa = texel_point(a, t), pb = texel_point(b, t), pc = texel_point(c, t);
    const double x0 = std::min({pa.x, pb.x, pc.x}), x1 = std::max({pa.x, pb.x, pc.x});
    const double y0 = std::min({pa.y, pb.y, pc.y}), y1 = std::max({pa.y, pb.y, pc.y});
    extent = std::max({extent, x1 - x0, y1 - y0});
    double l = INFINITY, h = -INFINITY;
    if (opt_.filter == Filter::Linear)
      t.range(int64_t(ffloor(x0 - 0.5)), int64_t(ffloor(x1 - 0.5)) + 1, int64_t(ffloor(y0 - 0.5)),
              int64_t(ffloor(y1 - 0.5)) + 1, l, h);
    else
      t.range(int64_t(fceil(x0) - 1), int64_t(ffloor(x1)), int64_t(fceil(y0) - 1), int64_t(ffloor(y1)), l, h);
    return classify(l, h, t.cutoff());
  }

  // The state the influencing texels prove (Exact::cover), over every texture.
  int cover(UV a, UV b, UV c) const {
    int s = -1;
    for (size_t m = 0; m < tex_.size(); ++m) {
      const int above = exact_[m].cover(texel_point(a, tex_[m]), texel_point(b, tex_[m]), texel_point(c, tex_[m]));
      s = combine(s, above == 2 ? 2 : (above == 1) == opt_.opaque_above ? 1 : 0);
      if (s == 2) return 2;
    }
    return s;
  }

  // The state the box bound (Exact::box) proves in every texture, or 2.
  int box(UV a, UV b, UV c) const {
    int s = -1;
    for (size_t m = 0; m < tex_.size(); ++m) {
      Acc acc;
      if (!exact_[m].box(texel_point(a, tex_[m]), texel_point(b, tex_[m]), texel_point(c, tex_[m]), acc)) return 2;
      s = combine(s, classify(acc.lo, acc.hi, tex_[m].cutoff()));
      if (s == 2) return 2;
    }
    return s;
  }

  int exact(UV a, UV b, UV c) {
    int s = -1;
    const UV uv[3] = {a, b, c};
    for (size_t m = 0; m < tex_.size(); ++m) {
      Acc acc;
      exact_[m].range(texel_point(a, tex_[m]), texel_point(b, tex_[m]), texel_point(c, tex_[m]), uv, acc);
      s = combine(s, acc.ambiguous ? 2 : classify(acc.lo, acc.hi, tex_[m].cutoff()));
      if (s == 2) return 2;
    }
    return s;
  }

  void fill(uint64_t first, uint64_t count, uint32_t state) {
    counts_[state] += count;
    if (count >= 4) {
      static constexpr uint8_t kPattern[4] = {0x00, 0x55, 0xAA, 0xFF};
      std::memset(block_ + first / 4, kPattern[state], count / 4);
      return;
    }
    for (uint64_t i = first; i < first + count; ++i) block_[i >> 2] |= uint8_t(state << (2 * (i & 3)));
  }

  // Exact tests at inner nodes pay off while the footprint is a few texels wide.
  static constexpr double kExactExtent = 8.0;

  void node(const Pt& a, const Pt& b, const Pt& c, uint32_t depth, uint64_t index) {
    const uint64_t leaves = uint64_t(1) << (2 * (level_ - depth));
    if ((a.side | b.side | c.side) != 3) {  // the corners agree: try to prove the node uniform
      // bilinear, up to kBoxCells cells: the box bound first, which ends most of them (near a
      // contour the texels usually straddle the cutoff even where the surface does not);
      // what it leaves goes the way it would without it (bound, cover, exact), so it only
      // adds known states, all of them sound
      int s = opt_.filter == Filter::Linear ? box(a.uv, b.uv, c.uv) : 2;
      if (s != 2) return fill(index * leaves, leaves, uint32_t(s));
      double extent = 0;
      s = -1;
      for (const Texture& t : tex_) s = combine(s, bound(a.uv, b.uv, c.uv, t, extent));
      // wide footprints: the pyramid walk over the texels that matter, cheaper than the
      // exact test there
      if (s == 2 && extent > kExactExtent) s = cover(a.uv, b.uv, c.uv);
      if (s == 2 && (depth == level_ || extent <= kExactExtent)) s = exact(a.uv, b.uv, c.uv);
      if (s != 2) return fill(index * leaves, leaves, uint32_t(s));
      if (depth == level_) return fill(index, 1, unknown(a, b, c));
    } else if (depth == level_) {
      return fill(index, 1, unknown(a, b, c));
    }
    auto mid = [&](const Pt& p, const Pt& q) { return point(UV{0.5 * (p.uv.u + q.uv.u), 0.5 * (p.uv.v + q.uv.v)}); };
    const Pt ab = mid(a, b), bc = mid(b, c), ac = mid(a, c);
    // bird-curve children: (w, uw, vw), (vw, uv, uw), (uw, u, uv), (uv, vw, v)
    node(a, ab, ac, depth + 1, 4 * index);
    node(ac, bc, ab, depth + 1, 4 * index + 1);
    node(ab, b, bc, depth + 1, 4 * index + 2);
    node(bc, ac, c, depth + 1, 4 * index + 3);
  }

  uint32_t unknown(const Pt& a, const Pt& b, const Pt& c) const {
    switch (opt_.promotion) {
      case Promotion::ForceOpaque: return uint32_t(State::UnknownOpaque);
      case Promotion::ForceTransparent: return uint32_t(State::UnknownTransparent);
      case Promotion::Nearest: break;
    }
    // the unknown variant of the state at the centroid (in the first image; undecided: opaque)
    const UV m{(a.uv.u + b.uv.u + c.uv.u) / 3, (a.uv.v + b.uv.v + c.uv.v) / 3};
    const int s = exact_[0].side(texel_point(m, tex_[0]), m);
    return s == 2 || opaque_sign(s) ? uint32_t(State::UnknownOpaque) : uint32_t(State::UnknownTransparent);
  }

  const std::vector<Texture>& tex_;
  const BakeOptions& opt_;
  std::vector<Exact> exact_;
  uint32_t level_ = 0;
  uint8_t* block_ = nullptr;
  uint64_t* counts_ = nullptr;
};

// A zero-filled byte buffer from allocate_pages (populated, huge pages where available).
class PageBuffer {
 public:
  explicit PageBuffer(uint64_t bytes) : bytes_(std::max<uint64_t>(1, bytes)) {
    data_ = static_cast<uint8_t*>(allocate_pages(bytes_));
    if (!data_) throw std::bad_alloc();
  }
  PageBuffer(const PageBuffer&) = delete;
  PageBuffer& operator=(const PageBuffer&) = delete;
  ~PageBuffer() { release_pages(data_, bytes_); }
  uint8_t* data() { return data_; }
  const uint8_t* data() const { return data_; }

 private:
  uint64_t bytes_;
  uint8_t* data_;
};

uint64_t hash_bytes(const uint8_t* p, size_t n) {
  uint64_t h = 1469598103934665603ull;  // FNV-1a, 8 bytes at a time
  size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    uint64_t w;
    std::memcpy(&w, p + i, 8);
    h = (h ^ w) * 1099511628211ull;
    h ^= h >> 29;
  }
  for (; i < n; ++i) h = (h ^ p[i]) * 1099511628211ull;
  return h;
}

}  // namespace

uint64_t array_bound(const uint8_t* levels, uint32_t triangle_count, Format format) {
  uint64_t total = 0;
  for (uint32_t t = 0; t < triangle_count; ++t) total += block_bytes(format, std::min<uint32_t>(levels[t], kMaxLevel));
  return total;
}

void alpha_ranges(uint32_t count, const double* uv, const Image* images, uint32_t image_count,
                  const BakeOptions& options, double* min_alpha, double* max_alpha) {
  std::vector<Texture> textures;
  textures.reserve(image_count);
  for (uint32_t m = 0; m < image_count; ++m) textures.emplace_back(images[m], options);
  for (uint32_t k = 0; k < count; ++k) {
    double lo = INFINITY, hi = -INFINITY;
    for (const Texture& t : textures) {
      const UV c[3] = {{uv[6 * k], uv[6 * k + 1]}, {uv[6 * k + 2], uv[6 * k + 3]}, {uv[6 * k + 4], uv[6 * k + 5]}};
      Acc acc;
      Exact(t, options.filter, options.compare, false)
          .range(texel_point(c[0], t), texel_point(c[1], t), texel_point(c[2], t), c, acc);
      // back to alpha: a correctly rounded quotient, so a tie (exactly 255 * cutoff) is
      // exactly the cutoff
      lo = std::min(lo, acc.lo / t.scale()), hi = std::max(hi, acc.hi / t.scale());
    }
    min_alpha[k] = lo;
    max_alpha[k] = hi;
  }
}

BakeResult bake(const BakeInput& in, const BakeOptions& opt, const BakeOutput& out) {
  BakeResult r;
  const auto canceled = [&opt] {
    return opt.cancel && std::atomic_ref<uint32_t>(*const_cast<uint32_t*>(opt.cancel)).load(std::memory_order_relaxed);
  };
  const uint32_t T = in.triangle_count;
  for (uint32_t t = 0; t < T; ++t)
    if (in.levels[t] > kMaxLevel) return r.status = BakeStatus::BadLevel, r;
  for (uint64_t i = 0; i < uint64_t(T) * 3; ++i)
    if (in.indices[i] >= in.vertex_count) return r.status = BakeStatus::BadIndex, r;
  if (in.image_count == 0) return r.status = BakeStatus::BadImage, r;
  for (uint32_t m = 0; m < in.image_count; ++m)
    if (!in.images[m].width || !in.images[m].height || !in.images[m].alpha == !in.images[m].alpha_u8)
      return r.status = BakeStatus::BadImage, r;
  detail::Workers workers(opt.threads);
  std::vector<Texture> textures;
  textures.reserve(in.image_count);
  for (uint32_t m = 0; m < in.image_count; ++m) textures.emplace_back(in.images[m], opt);

  // Distinct bakes: bit-identical UVs (in index order) and level, in first-use order.
  struct Key {
    uint32_t bits[6];
    uint8_t level;
    bool operator==(const Key& o) const { return level == o.level && std::memcmp(bits, o.bits, sizeof bits) == 0; }
  };
  struct KeyHash {
    size_t operator()(const Key& k) const {
      return size_t(hash_bytes(reinterpret_cast<const uint8_t*>(k.bits), sizeof k.bits) ^ k.level);
    }
  };
  std::vector<uint32_t> bake_of(T, UINT32_MAX);  // per triangle: its bake, or UINT32_MAX (non-finite)
  std::vector<uint32_t> bake_tri;                // per bake: its first triangle
  {
    std::unordered_map<Key, uint32_t, KeyHash> seen;
    for (uint32_t t = 0; t < T; ++t) {
      Key k{};
      bool finite = true;
      for (int c = 0; c < 3; ++c)
        for (int d = 0; d < 2; ++d) {
          const float x = in.uvs[2 * size_t(in.indices[3 * t + c]) + d];
          finite &= std::isfinite(x);
          std::memcpy(&k.bits[2 * c + d], &x, 4);
        }
      k.level = in.levels[t];
      if (!finite) {
        ++r.nonfinite_triangles;
        continue;
      }
      if (!opt.dedup) {
        bake_of[t] = uint32_t(bake_tri.size());
        bake_tri.push_back(t);
        continue;
      }
      const auto [it, fresh] = seen.emplace(k, uint32_t(bake_tri.size()));
      if (fresh) bake_tri.push_back(t);
      bake_of[t] = it->second;
    }
  }
  const uint32_t B = uint32_t(bake_tri.size());
  r.bakes = B;
  // Scratch: every bake's 4-state block.
  std::vector<uint64_t> start(B + 1, 0);
  for (uint32_t b = 0; b < B; ++b) start[b + 1] = start[b] + block_bytes(Format::FourState, in.levels[bake_tri[b]]);
  PageBuffer scratch(start[B]);
  // Tasks: whole bakes when there are plenty, else subtrees of up to three levels down (so
  // a few large triangles still spread over the threads); each writes only its own leaves.
  struct Task {
    uint32_t bake, depth;
    uint64_t index;
  };
  std::vector<Task> tasks;
  const bool split = opt.threads > 1 && uint64_t(B) < uint64_t(opt.threads) * 64;
  for (uint32_t b = 0; b < B; ++b) {
    const uint32_t lv = in.levels[bake_tri[b]];
    const uint32_t depth = split && lv >= 2 ? std::min<uint32_t>(3, lv - 1) : 0;
    for (uint64_t n = 0; n < (uint64_t(1) << (2 * depth)); ++n) tasks.push_back({b, depth, n});
  }
  std::vector<std::array<uint64_t, 4>> counts(tasks.size(), {0, 0, 0, 0});
  if (out.progress) {
    uint64_t total = 0;
    for (uint32_t b = 0; b < B; ++b) total += uint64_t(1) << (2 * in.levels[bake_tri[b]]);
    std::atomic_ref<uint64_t>(out.progress[0]).store(0, std::memory_order_relaxed);
    std::atomic_ref<uint64_t>(out.progress[1]).store(total, std::memory_order_relaxed);
  }
  {
    workers.parallel_for(
        uint32_t(tasks.size()),
        [&](uint32_t k) {
          if (canceled()) return;  // the rest of the loop is skipped; reported below
          const Task& task = tasks[k];
          const uint32_t t = bake_tri[task.bake];
          UV c[3];
          for (int i = 0; i < 3; ++i)
            c[i] = {in.uvs[2 * size_t(in.indices[3 * t + i])], in.uvs[2 * size_t(in.indices[3 * t + i]) + 1]};
          TriangleBaker(textures, opt)
              .bake(c, in.levels[t], task.depth, task.index, scratch.data() + start[task.bake], counts[k].data());
          if (out.progress)
            std::atomic_ref<uint64_t>(*out.progress)
                .fetch_add(counts[k][0] + counts[k][1] + counts[k][2] + counts[k][3], std::memory_order_relaxed);
        },
        1, 1);  // one task at a time: their costs differ by orders of magnitude
  }
  if (canceled()) return r.status = BakeStatus::Canceled, r;
  std::vector<std::array<uint64_t, 4>> bake_counts(B, {0, 0, 0, 0});
  for (size_t k = 0; k < tasks.size(); ++k)
    for (int i = 0; i < 4; ++i) bake_counts[tasks[k].bake][i] += counts[k][i];

  // Per bake: the output block (2-state packed if asked) or a special index; and its hash.
  const bool two = opt.format == Format::TwoState;
  std::vector<int32_t> special(B, 0);  // < 0: special index
  std::vector<uint64_t> hash(B, 0);
  std::vector<uint64_t> ostart(B + 1, 0);
  for (uint32_t b = 0; b < B; ++b) ostart[b + 1] = ostart[b] + block_bytes(opt.format, in.levels[bake_tri[b]]);
  // 4-state blocks are the scratch itself; 2-state ones are packed into their own buffer
  PageBuffer packed(two ? ostart[B] : 0);
  const uint8_t* blocks = two ? packed.data() : scratch.data();
  static constexpr auto kLow = [] {  // bit 0 of each 2-bit state of a byte -> 4 bits
    std::array<uint8_t, 256> t{};
    for (uint32_t v = 0; v < 256; ++v) t[v] = uint8_t((v & 1) | ((v >> 1) & 2) | ((v >> 2) & 4) | ((v >> 3) & 8));
    return t;
  }();
  workers.parallel_for(B, [&](uint32_t b) {
    const uint32_t lv = in.levels[bake_tri[b]];
    const uint64_t n = uint64_t(1) << (2 * lv);
    const uint8_t* src = scratch.data() + start[b];
    const uint64_t len = ostart[b + 1] - ostart[b];
    uint32_t first = src[0] & 3;
    bool uniform = true;
    if (two) {
      uint8_t* dst = packed.data() + ostart[b];
      if (n >= 8) {
        for (uint64_t j = 0; j < len; ++j) dst[j] = uint8_t(kLow[src[2 * j]] | (kLow[src[2 * j + 1]] << 4));
        const uint8_t all = (first & 1) ? 0xFF : 0x00;
        uint32_t differ = 0;
        for (uint64_t j = 0; j < len; ++j) differ |= uint32_t(dst[j] != all);
        uniform = differ == 0;
      } else {
        const uint8_t mask = uint8_t((1u << n) - 1);
        dst[0] = uint8_t(kLow[src[0]] & mask);
        uniform = dst[0] == 0 || dst[0] == mask;
      }
      first &= 1;
      if (uniform && opt.special_indices) special[b] = first ? kFullyOpaque : kFullyTransparent;
    } else {
      uniform = bake_counts[b][first] == n;  // the bake counted its states
      if (uniform && opt.special_indices) special[b] = -int32_t(first) - 1;
    }
  });
  // Hashes, only where another block of the same level could be equal.
  if (opt.dedup) {
    std::array<uint32_t, kMaxLevel + 1> per_level{};
    for (uint32_t b = 0; b < B; ++b) per_level[in.levels[bake_tri[b]]] += special[b] == 0;
    workers.parallel_for(B, [&](uint32_t b) {
      const uint32_t lv = in.levels[bake_tri[b]];
      if (!special[b] && per_level[lv] > 1)
        hash[b] = hash_bytes(blocks + ostart[b], ostart[b + 1] - ostart[b]) * 31 + lv;
    });
  }

  // Distinct blocks (byte comparison), in first-use order over the triangles.
  std::vector<uint32_t> omm_of_bake(B, UINT32_MAX);
  std::vector<uint32_t> omm_bake;  // per OMM: the bake holding its bytes
  {
    std::unordered_map<uint64_t, std::vector<uint32_t>> by_hash;
    for (uint32_t t = 0; t < T; ++t) {
      const uint32_t b = bake_of[t];
      if (b == UINT32_MAX || special[b] || omm_of_bake[b] != UINT32_MAX) continue;
      const uint8_t* p = blocks + ostart[b];
      const size_t len = ostart[b + 1] - ostart[b];
      const uint32_t lv = in.levels[bake_tri[b]];
      uint32_t found = UINT32_MAX;
      if (opt.dedup) {
        auto& bucket = by_hash[hash[b]];
        for (const uint32_t o : bucket) {
          const uint32_t ob = omm_bake[o];
          if (in.levels[bake_tri[ob]] == lv && std::memcmp(blocks + ostart[ob], p, len) == 0) {
            found = o;
            break;
          }
        }
        if (found == UINT32_MAX) bucket.push_back(uint32_t(omm_bake.size()));
      }
      if (found == UINT32_MAX) {
        found = uint32_t(omm_bake.size());
        omm_bake.push_back(b);
      }
      omm_of_bake[b] = found;
    }
  }
  // Layout: larger blocks first (stable), so offsets are multiples of the block size.
  const uint32_t O = uint32_t(omm_bake.size());
  std::vector<uint32_t> order(O);
  for (uint32_t o = 0; o < O; ++o) order[o] = o;
  std::stable_sort(order.begin(), order.end(), [&](uint32_t x, uint32_t y) {
    return in.levels[bake_tri[omm_bake[x]]] > in.levels[bake_tri[omm_bake[y]]];
  });
  std::vector<uint32_t> slot(O);
  std::vector<uint64_t> place(O + 1, 0);  // by layout position
  for (uint32_t k = 0; k < O; ++k) {
    const uint32_t b = omm_bake[order[k]];
    slot[order[k]] = k;
    place[k + 1] = place[k] + (ostart[b + 1] - ostart[b]);
  }
  const uint64_t offset = place[O];
  if (offset > out.array_capacity || offset > UINT32_MAX) {
    r.status = BakeStatus::BufferTooSmall;
    r.array_size = offset;
    return r;
  }
  // Copies in pieces of at most 1 MiB, so a few large blocks spread over the threads too.
  constexpr uint64_t kPiece = uint64_t(1) << 20;
  std::vector<std::pair<uint32_t, uint64_t>> pieces;  // (layout position, offset in the block)
  for (uint32_t k = 0; k < O; ++k)
    for (uint64_t at = 0; at < place[k + 1] - place[k]; at += kPiece) pieces.emplace_back(k, at);
  workers.parallel_for(uint32_t(pieces.size()), [&](uint32_t i) {
    const auto [k, at] = pieces[i];
    const uint32_t b = omm_bake[order[k]];
    std::memcpy(out.array + place[k] + at, blocks + ostart[b] + at, std::min(kPiece, place[k + 1] - place[k] - at));
  });
  workers.parallel_for(O, [&](uint32_t k) {
    const uint32_t b = omm_bake[order[k]];
    const uint32_t off32 = uint32_t(place[k]);
    const uint16_t lv = in.levels[bake_tri[b]], fmt = uint16_t(opt.format);
    std::memcpy(out.descriptors + 8 * size_t(k), &off32, 4);
    std::memcpy(out.descriptors + 8 * size_t(k) + 4, &lv, 2);
    std::memcpy(out.descriptors + 8 * size_t(k) + 6, &fmt, 2);
  });
  for (uint32_t t = 0; t < T; ++t) {
    const uint32_t b = bake_of[t];
    if (b == UINT32_MAX) {
      out.indices[t] = kFullyUnknownOpaque;
      r.states[3] += uint64_t(1) << (2 * in.levels[t]);
      continue;
    }
    out.indices[t] = special[b] ? special[b] : int32_t(slot[omm_of_bake[b]]);
    for (int s = 0; s < 4; ++s) r.states[s] += bake_counts[b][s];
  }
  r.array_size = offset;
  r.omm_count = O;
  return r;
}

}  // namespace microbake::omm
