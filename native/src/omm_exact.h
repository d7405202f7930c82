// Internal to native/src (omm_bake.cpp): the exact minimum and maximum of the alpha over
// a closed triangle, the test a micro-triangle's state is decided by, with the error-free
// arithmetic it needs at ties. Header only: called per node of the baker's walk.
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
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

#include "microbake/omm.h"
#include "omm_texture.h"

// Internal linkage, as when this lived in omm_bake.cpp (its one includer): the compiler
// inlines and specialises these for the baker exactly as before the split.
namespace microbake::omm {
namespace {

// floor / ceil without a libm call (the baseline x86-64 target has no roundsd): exact for
// every double; the conversion handles |x| < 2^52, beyond which x is already whole.
// Always inlined: called several times per node, where a call costs more than the work.
[[gnu::always_inline]] inline double ffloor(double x) {
  if (!(std::abs(x) < 4503599627370496.0)) [[unlikely]]
    return std::floor(x);  // whole, infinite or NaN
  const double t = double(int64_t(x));
  return t > x ? t - 1 : t;
}
[[gnu::always_inline]] inline double fceil(double x) {
  if (!(std::abs(x) < 4503599627370496.0)) [[unlikely]]
    return std::ceil(x);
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

}  // namespace
}  // namespace microbake::omm
