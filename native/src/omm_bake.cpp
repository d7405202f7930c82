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
#include <memory>
#include <new>
#include <unordered_map>
#include <vector>

#include "microbake/omm.h"
#include "microbake/pages.h"
#include "workers.h"

namespace microbake::omm {
namespace {

int64_t floor_div(int64_t a, int64_t b) {
  int64_t q = a / b;
  if ((a % b != 0) && ((a < 0) != (b < 0))) --q;
  return q;
}
int64_t mod(int64_t a, int64_t b) {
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

// One image with its addressing and min/max pyramid.
class Texture {
 public:
  // `workers` (optional) share the pyramid's rows.
  Texture(const Image& img, const BakeOptions& opt, detail::Workers* workers = nullptr)
      : img_(img), ax_{opt.address_u, img.width}, ay_{opt.address_v, img.height}, border_(opt.border_alpha) {
    alpha_ = img.alpha;
    if (!alpha_) {  // UNORM8: byte / 255, as a shader's sampler sees it
      // uninitialised (new float[]), so the pages are first touched by the threads that fill them
      own_.reset(new float[size_t(img.width) * img.height]);
      auto convert = [&](uint32_t y) {
        const uint8_t* src = img.alpha_u8 + size_t(y) * img.width;
        float* dst = own_.get() + size_t(y) * img.width;
        for (uint32_t x = 0; x < img.width; ++x) dst[x] = float(src[x]) / 255.0f;
      };
      if (workers && size_t(img.width) * img.height >= 65536)
        workers->parallel_for(img.height, convert);
      else
        for (uint32_t y = 0; y < img.height; ++y) convert(y);
      alpha_ = own_.get();
    }
    // level 0 is the image itself (min = max = alpha); level k holds min/max of 2^k x 2^k
    // texels
    uint32_t w = img.width, h = img.height;
    levels_.push_back({w, h, nullptr, nullptr});
    while (w > 1 || h > 1) {
      const Level& p = levels_.back();
      const float* pmn = levels_.size() == 1 ? alpha_ : p.mn.get();
      const float* pmx = levels_.size() == 1 ? alpha_ : p.mx.get();
      const uint32_t w2 = (w + 1) / 2, h2 = (h + 1) / 2;
      Level q{w2, h2, std::unique_ptr<float[]>(new float[size_t(w2) * h2]),
              std::unique_ptr<float[]>(new float[size_t(w2) * h2])};
      auto row = [&, w, h, w2](uint32_t y) {
        const size_t r0 = size_t(2 * y) * w, r1 = size_t(std::min(2 * y + 1, h - 1)) * w;
        for (uint32_t x = 0; x < w2; ++x) {
          const uint32_t x0 = 2 * x, x1 = std::min(2 * x + 1, w - 1);
          q.mn[size_t(y) * w2 + x] =
              std::min(std::min(pmn[r0 + x0], pmn[r0 + x1]), std::min(pmn[r1 + x0], pmn[r1 + x1]));
          q.mx[size_t(y) * w2 + x] =
              std::max(std::max(pmx[r0 + x0], pmx[r0 + x1]), std::max(pmx[r1 + x0], pmx[r1 + x1]));
        }
      };
      if (workers && size_t(w2) * h2 >= 65536)
        workers->parallel_for(h2, row);
      else
        for (uint32_t y = 0; y < h2; ++y) row(y);
      levels_.push_back(std::move(q));
      w = w2, h = h2;
    }
  }

  const float* row(int64_t j) const { return alpha_ + size_t(j) * img_.width; }
  uint32_t width() const { return img_.width; }
  uint32_t height() const { return img_.height; }

  float texel(int64_t i, int64_t j) const {
    const int64_t x = ax_.map(i), y = ay_.map(j);
    if (x < 0 || y < 0) return border_;
    return alpha_[size_t(y) * img_.width + size_t(x)];
  }

  // Min/max of a superset of the texels that integer coordinates [x0, x1] x [y0, y1] reach.
  void range(int64_t x0, int64_t x1, int64_t y0, int64_t y1, float& lo, float& hi) const {
    const Axis::Span sx = ax_.span(x0, x1), sy = ay_.span(y0, y1);
    if (sx.border || sy.border) lo = std::min(lo, border_), hi = std::max(hi, border_);
    for (int a = 0; a < sx.count; ++a)
      for (int b = 0; b < sy.count; ++b) block_range(sx.lo[a], sx.hi[a], sy.lo[b], sy.hi[b], lo, hi);
  }

 private:
  struct Level {
    uint32_t w, h;
    std::unique_ptr<float[]> mn, mx;  // every element written by the constructor
  };
  // Over valid texel indices: the pyramid level where the rectangle spans at most 2 x 2 cells.
  void block_range(int64_t x0, int64_t x1, int64_t y0, int64_t y1, float& lo, float& hi) const {
    uint32_t k = 0;
    while (k + 1 < levels_.size() && ((x1 >> k) - (x0 >> k) > 1 || (y1 >> k) - (y0 >> k) > 1)) ++k;
    const Level& l = levels_[k];
    const float* mn = k ? l.mn.get() : alpha_;
    const float* mx = k ? l.mx.get() : alpha_;
    for (int64_t y = y0 >> k; y <= (y1 >> k); ++y)
      for (int64_t x = x0 >> k; x <= (x1 >> k); ++x) {
        lo = std::min(lo, mn[size_t(y) * l.w + size_t(x)]);
        hi = std::max(hi, mx[size_t(y) * l.w + size_t(x)]);
      }
  }

  Image img_;
  const float* alpha_ = nullptr;  // img_.alpha, or own_ for UNORM8 input
  std::unique_ptr<float[]> own_;
  Axis ax_, ay_;
  float border_;
  std::vector<Level> levels_;
};

struct P2 {
  double x, y;
};

// Exact min/max of the alpha over the closed triangle a, b, c (texel space) for one texture.
class Exact {
 public:
  Exact(const Texture& t, Filter f) : t_(t), filter_(f) {}

  void range(P2 a, P2 b, P2 c, double& lo, double& hi) const {
    if (filter_ == Filter::Nearest)
      nearest(a, b, c, lo, hi);
    else
      bilinear(a, b, c, lo, hi);
  }

  // What the sampler returns at one point (nearest: the texel floor() picks).
  double value(P2 p) const {
    if (filter_ == Filter::Nearest) return t_.texel(int64_t(std::floor(p.x)), int64_t(std::floor(p.y)));
    return f(p.x, p.y);
  }

 private:
  // The four texels of centre-grid cell (i, j): (i, j), (i+1, j), (i, j+1), (i+1, j+1).
  void quad(int64_t i, int64_t j, double q[4]) const {
    if (i >= 0 && j >= 0 && i + 1 < int64_t(t_.width()) && j + 1 < int64_t(t_.height())) {  // no addressing
      const float* row = t_.row(j) + i;
      q[0] = row[0], q[1] = row[1];
      row += t_.width();
      q[2] = row[0], q[3] = row[1];
      return;
    }
    q[0] = t_.texel(i, j), q[1] = t_.texel(i + 1, j), q[2] = t_.texel(i, j + 1), q[3] = t_.texel(i + 1, j + 1);
  }

  double f(double X, double Y) const {  // bilinear at texel-space point
    const double x = X - 0.5, y = Y - 0.5;
    const double fx0 = std::floor(x), fy0 = std::floor(y);
    double q[4];
    quad(int64_t(fx0), int64_t(fy0), q);
    const double fx = x - fx0, fy = y - fy0;
    return (q[0] * (1 - fx) + q[1] * fx) * (1 - fy) + (q[2] * (1 - fx) + q[3] * fx) * fy;
  }

  static void take(double v, double& lo, double& hi) { lo = std::min(lo, v), hi = std::max(hi, v); }

  // Along segment p -> q: the ends, the crossings of the centre grid lines and the
  // stationary point of each piece.
  void edge(P2 p, P2 q, double& lo, double& hi) const {
    const double dx = q.x - p.x, dy = q.y - p.y;
    double ts[4096];
    int n = 0;
    ts[n++] = 0.0;
    ts[n++] = 1.0;
    auto crossings = [&](double from, double d) {  // t where from + t d = k + 1/2
      if (d == 0) return;
      const double a = std::min(from, from + d), b = std::max(from, from + d);
      for (double k = std::ceil(a - 0.5); k + 0.5 <= b && n < 4000; k += 1.0) {
        const double t = (k + 0.5 - from) / d;
        if (t > 0 && t < 1) ts[n++] = t;
      }
    };
    crossings(p.x, dx);
    crossings(p.y, dy);
    if (n >= 4000) {  // a very long edge: fall back to every texel the segment can reach
      bbox_texels(std::min(p.x, q.x), std::max(p.x, q.x), std::min(p.y, q.y), std::max(p.y, q.y), lo, hi);
      return;
    }
    std::sort(ts, ts + n);
    // Each piece lies in one cell (the one holding its midpoint), where f = q0 + b x + c y +
    // d x y in cell coordinates: quadratic along the piece, evaluated at its ends and at its
    // stationary point.
    for (int k = 0; k + 1 < n; ++k) {
      const double t0 = ts[k], t1 = ts[k + 1];
      if (t1 <= t0) continue;
      const double tm = 0.5 * (t0 + t1);
      const double ci = std::floor(p.x + tm * dx - 0.5), cj = std::floor(p.y + tm * dy - 0.5);
      double tq[4];
      quad(int64_t(ci), int64_t(cj), tq);
      const double kb = tq[1] - tq[0], kc = tq[2] - tq[0], kd = tq[0] - tq[1] - tq[2] + tq[3];
      const double ox = p.x - ci - 0.5, oy = p.y - cj - 0.5;  // p in cell coordinates
      auto at = [&](double t) {
        const double x = ox + t * dx, y = oy + t * dy;
        return tq[0] + kb * x + kc * y + kd * x * y;
      };
      take(at(t0), lo, hi);
      take(at(t1), lo, hi);
      const double gamma = kd * dx * dy, beta = kb * dx + kc * dy + kd * (ox * dy + oy * dx);  // in t
      if (gamma != 0) {
        const double t = -beta / (2 * gamma);
        if (t > t0 && t < t1) take(at(t), lo, hi);
      }
    }
  }

  // Every texel a bilinear footprint over the box can reach (a superset, for degenerate
  // extremes only).
  void bbox_texels(double x0, double x1, double y0, double y1, double& lo, double& hi) const {
    float l = INFINITY, h = -INFINITY;
    t_.range(int64_t(std::floor(x0 - 0.5)), int64_t(std::floor(x1 - 0.5)) + 1, int64_t(std::floor(y0 - 0.5)),
             int64_t(std::floor(y1 - 0.5)) + 1, l, h);
    take(l, lo, hi);
    take(h, lo, hi);
  }

  // The triangle inside one cell of the centre grid: f = t00 + b x + c y + d x y there, with
  // its extremes at the corners or at an edge's stationary point.
  bool one_cell(P2 a, P2 b, P2 c, double& lo, double& hi) const {
    const double i = std::floor(a.x - 0.5), j = std::floor(a.y - 0.5);
    if (std::floor(b.x - 0.5) != i || std::floor(c.x - 0.5) != i || std::floor(b.y - 0.5) != j ||
        std::floor(c.y - 0.5) != j)
      return false;
    const int64_t ii = int64_t(i), jj = int64_t(j);
    const double t00 = t_.texel(ii, jj), t10 = t_.texel(ii + 1, jj), t01 = t_.texel(ii, jj + 1),
                 t11 = t_.texel(ii + 1, jj + 1);
    const double kb = t10 - t00, kc = t01 - t00, kd = t00 - t10 - t01 + t11;
    auto at = [&](double x, double y) { return t00 + kb * x + kc * y + kd * x * y; };
    const double ox = i + 0.5, oy = j + 0.5;
    const P2 v[3] = {{a.x - ox, a.y - oy}, {b.x - ox, b.y - oy}, {c.x - ox, c.y - oy}};
    for (int e = 0; e < 3; ++e) {
      const P2 p = v[e], q = v[(e + 1) % 3];
      take(at(p.x, p.y), lo, hi);
      const double dx = q.x - p.x, dy = q.y - p.y;
      const double gamma = kd * dx * dy, beta = kb * dx + kc * dy + kd * (p.x * dy + p.y * dx);
      if (gamma != 0) {
        const double t = -beta / (2 * gamma);
        if (t > 0 && t < 1) take(at(p.x + t * dx, p.y + t * dy), lo, hi);
      }
    }
    return true;
  }

  void bilinear(P2 a, P2 b, P2 c, double& lo, double& hi) const {
    if (one_cell(a, b, c, lo, hi)) return;
    edge(a, b, lo, hi);
    edge(b, c, lo, hi);
    edge(c, a, lo, hi);
    // texel centres strictly inside (those on the boundary are on the edges)
    const double area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
    if (area == 0) return;
    const double y0 = std::min({a.y, b.y, c.y}), y1 = std::max({a.y, b.y, c.y});
    const double x0 = std::min({a.x, b.x, c.x}), x1 = std::max({a.x, b.x, c.x});
    if ((x1 - x0) * (y1 - y0) > 4.0e6) {  // huge: the pyramid bound of the box
      bbox_texels(x0, x1, y0, y1, lo, hi);
      return;
    }
    const double s = area > 0 ? 1.0 : -1.0;
    for (double cy = std::ceil(y0 - 0.5) + 0.5; cy <= y1; cy += 1.0) {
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
      for (double cx = std::ceil(xl - 0.5) + 0.5; cx <= xr; cx += 1.0) take(t_.texel(int64_t(cx - 0.5), jrow), lo, hi);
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

  void nearest(P2 a, P2 b, P2 c, double& lo, double& hi) const {
    const double x0 = std::min({a.x, b.x, c.x}), x1 = std::max({a.x, b.x, c.x});
    const double y0 = std::min({a.y, b.y, c.y}), y1 = std::max({a.y, b.y, c.y});
    if (std::floor(x0) == std::floor(x1) && std::floor(y0) == std::floor(y1) && x0 != std::floor(x0) &&
        y0 != std::floor(y0)) {  // inside one open cell
      take(t_.texel(int64_t(std::floor(x0)), int64_t(std::floor(y0))), lo, hi);
      return;
    }
    // cells touching the box; a coordinate on a cell edge touches both cells
    const int64_t i0 = int64_t(std::ceil(x0) - 1), i1 = int64_t(std::floor(x1));
    const int64_t j0 = int64_t(std::ceil(y0) - 1), j1 = int64_t(std::floor(y1));
    if ((i1 - i0 + 1) * (j1 - j0 + 1) > 4000000) {
      float l = INFINITY, h = -INFINITY;
      t_.range(i0, i1, j0, j1, l, h);
      take(l, lo, hi);
      take(h, lo, hi);
      return;
    }
    for (int64_t j = j0; j <= j1; ++j)
      for (int64_t i = i0; i <= i1; ++i)
        if (touches(a, b, c, double(i), double(j))) take(t_.texel(i, j), lo, hi);
  }

  const Texture& t_;
  Filter filter_;
};

struct UV {
  double u, v;
};

class TriangleBaker {
 public:
  TriangleBaker(const std::vector<Texture>& textures, const BakeOptions& opt) : tex_(textures), opt_(opt) {
    for (const Texture& t : textures) exact_.emplace_back(t, opt.filter);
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

  // The side of an alpha value: true = opaque.
  bool opaque(double a) const {
    const bool above = opt_.compare == Compare::Greater ? a > opt_.cutoff : a >= opt_.cutoff;
    return above == opt_.opaque_above;
  }

 private:
  // A corner and the sides its samples fall on over the images: bit 0 opaque, bit 1
  // transparent (3: the images disagree).
  struct Pt {
    UV uv;
    uint32_t side;
  };

  Pt point(UV p) const {
    uint32_t side = 0;
    for (size_t m = 0; m < tex_.size(); ++m) side |= opaque(exact_[m].value(texel_point(p, tex_[m]))) ? 1u : 2u;
    return {p, side};
  }

  // The state implied by an alpha range: T, O, or 2 for mixed.
  int classify(double lo, double hi) const {
    const bool olo = opaque(lo), ohi = opaque(hi);  // opaque() is monotone in the alpha
    if (olo != ohi) return 2;
    return olo ? 1 : 0;
  }

  static P2 texel_point(UV p, const Texture& t) { return {p.u * t.width(), p.v * t.height()}; }

  // Superset bound of the alpha over the triangle's footprint in one texture; also reports
  // the footprint's size in texels.
  void bound(UV a, UV b, UV c, const Texture& t, double& lo, double& hi, double& extent) const {
    const P2 pa = texel_point(a, t), pb = texel_point(b, t), pc = texel_point(c, t);
    const double x0 = std::min({pa.x, pb.x, pc.x}), x1 = std::max({pa.x, pb.x, pc.x});
    const double y0 = std::min({pa.y, pb.y, pc.y}), y1 = std::max({pa.y, pb.y, pc.y});
    extent = std::max({extent, x1 - x0, y1 - y0});
    float l = INFINITY, h = -INFINITY;
    if (opt_.filter == Filter::Linear)
      t.range(int64_t(std::floor(x0 - 0.5)), int64_t(std::floor(x1 - 0.5)) + 1, int64_t(std::floor(y0 - 0.5)),
              int64_t(std::floor(y1 - 0.5)) + 1, l, h);
    else
      t.range(int64_t(std::ceil(x0) - 1), int64_t(std::floor(x1)), int64_t(std::ceil(y0) - 1), int64_t(std::floor(y1)),
              l, h);
    lo = std::min(lo, double(l)), hi = std::max(hi, double(h));
  }

  int exact(UV a, UV b, UV c) const {
    double lo = INFINITY, hi = -INFINITY;
    for (size_t m = 0; m < tex_.size(); ++m)
      exact_[m].range(texel_point(a, tex_[m]), texel_point(b, tex_[m]), texel_point(c, tex_[m]), lo, hi);
    return classify(lo, hi);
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
      double lo = INFINITY, hi = -INFINITY, extent = 0;
      for (const Texture& t : tex_) bound(a.uv, b.uv, c.uv, t, lo, hi, extent);
      int s = classify(lo, hi);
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
    // the unknown variant of the state at the centroid (in the first image)
    const UV m{(a.uv.u + b.uv.u + c.uv.u) / 3, (a.uv.v + b.uv.v + c.uv.v) / 3};
    return opaque(exact_[0].value(texel_point(m, tex_[0]))) ? uint32_t(State::UnknownOpaque)
                                                            : uint32_t(State::UnknownTransparent);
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
  for (uint32_t m = 0; m < image_count; ++m) textures.emplace_back(images[m], options);
  for (uint32_t k = 0; k < count; ++k) {
    double lo = INFINITY, hi = -INFINITY;
    for (const Texture& t : textures) {
      auto p = [&](int c) { return P2{uv[6 * k + 2 * c] * t.width(), uv[6 * k + 2 * c + 1] * t.height()}; };
      Exact(t, options.filter).range(p(0), p(1), p(2), lo, hi);
    }
    min_alpha[k] = lo;
    max_alpha[k] = hi;
  }
}

BakeResult bake(const BakeInput& in, const BakeOptions& opt, const BakeOutput& out) {
  BakeResult r;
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
  for (uint32_t m = 0; m < in.image_count; ++m) textures.emplace_back(in.images[m], opt, &workers);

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
