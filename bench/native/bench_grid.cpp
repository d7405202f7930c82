// Bird-curve index arithmetic: the bit-parallel functions of native/src/bird_curve.cpp
// against a per-level descent (the way the spec defines the curve), same run, same inputs.
// Usage: bench_grid [LEVEL]   (bench/run_grid.sh builds and runs it; see docs/benchmarks.md)
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "microbake/bird_curve.h"

namespace mb = microbake;

namespace {

struct P {
  int64_t u, v;
};

// Baseline: point -> bird index by descending the recursion, one level per step, with the
// triangle's corners relabelled as bird-curve.md's child table says.
uint32_t descent_index(mb::GridCell c, uint32_t level) {
  const int64_t n = int64_t(1) << level;
  // centroid of the cell, times 3
  const int64_t cu = c.upper ? 3 * int64_t(c.u) + 2 : 3 * int64_t(c.u) + 1;
  const int64_t cv = c.upper ? 3 * int64_t(c.v) + 2 : 3 * int64_t(c.v) + 1;
  P w{0, 0}, u{3 * n, 0}, v{0, 3 * n};
  uint32_t index = 0;
  for (uint32_t d = 0; d < level; ++d) {
    const P uw{(u.u + w.u) / 2, (u.v + w.v) / 2}, uv{(u.u + v.u) / 2, (u.v + v.v) / 2},
        vw{(v.u + w.u) / 2, (v.v + w.v) / 2};
    const P kids[4][3] = {{w, uw, vw}, {vw, uv, uw}, {uw, u, uv}, {uv, vw, v}};
    uint32_t digit = 0;
    for (uint32_t k = 0; k < 4; ++k) {
      const P a = kids[k][0], b = kids[k][1], e = kids[k][2];
      auto side = [&](P p, P q) { return (q.u - p.u) * (cv - p.v) - (q.v - p.v) * (cu - p.u); };
      const int64_t s0 = side(a, b), s1 = side(b, e), s2 = side(e, a);
      if ((s0 >= 0 && s1 >= 0 && s2 >= 0) || (s0 <= 0 && s1 <= 0 && s2 <= 0)) {
        digit = k;
        break;
      }
    }
    w = kids[digit][0], u = kids[digit][1], v = kids[digit][2];
    index = (index << 2) | digit;
  }
  return index;
}

// Baseline: bird index -> corners by the same descent.
mb::MicroTriangle descent_triangle(uint32_t index, uint32_t level) {
  const int64_t n = int64_t(1) << level;
  P w{0, 0}, u{n, 0}, v{0, n};
  uint32_t flipped = 0;
  for (uint32_t d = 0; d < level; ++d) {
    const uint32_t digit = (index >> (2 * (level - 1 - d))) & 3;
    const P uw{(u.u + w.u) / 2, (u.v + w.v) / 2}, uv{(u.u + v.u) / 2, (u.v + v.v) / 2},
        vw{(v.u + w.u) / 2, (v.v + w.v) / 2};
    const P kids[4][3] = {{w, uw, vw}, {vw, uv, uw}, {uw, u, uv}, {uv, vw, v}};
    w = kids[digit][0], u = kids[digit][1], v = kids[digit][2];
    flipped ^= digit & 1;
  }
  return {{uint32_t(w.u), uint32_t(w.v)}, {uint32_t(u.u), uint32_t(u.v)}, {uint32_t(v.u), uint32_t(v.v)}, flipped};
}

template <class F>
double seconds(F&& f) {
  const auto t0 = std::chrono::steady_clock::now();
  f();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

int main(int argc, char** argv) {
  const uint32_t level = argc > 1 ? uint32_t(std::atoi(argv[1])) : 10;
  const uint32_t count = mb::triangle_count(level);
  std::vector<mb::GridCell> cells(count);
  for (uint32_t k = 0; k < count; ++k) cells[k] = mb::bird_triangle_cell(k, level);
  uint64_t sink = 0;
  bool same = true;

  const double t_fast_idx = seconds([&] {
    for (uint32_t k = 0; k < count; ++k) sink += mb::bird_triangle_index(cells[k], level);
  });
  const double t_base_idx = seconds([&] {
    for (uint32_t k = 0; k < count; ++k) {
      const uint32_t i = descent_index(cells[k], level);
      same = same && i == k;
      sink += i;
    }
  });
  const double t_fast_tri = seconds([&] {
    for (uint32_t k = 0; k < count; ++k) sink += mb::bird_triangle(k, level).v.u;
  });
  const double t_base_tri = seconds([&] {
    for (uint32_t k = 0; k < count; ++k) {
      const auto a = descent_triangle(k, level), b = mb::bird_triangle(k, level);
      same = same && a.w.u == b.w.u && a.w.v == b.w.v && a.v.u == b.v.u && a.flipped == b.flipped;
      sink += a.v.u;
    }
  });
  const double t_base_tri_only = t_base_tri - t_fast_tri;  // the loop above also calls the fast path
  std::printf("level %u, %u micro-triangles, results %s (sink %llu)\n", level, count, same ? "identical" : "DIFFER",
              (unsigned long long)(sink & 1));
  std::printf("cell -> bird index : bit ops %7.1f M/s, descent %7.1f M/s, ratio %.1fx\n", count / t_fast_idx / 1e6,
              count / t_base_idx / 1e6, t_base_idx / t_fast_idx);
  std::printf("bird index -> tri  : bit ops %7.1f M/s, descent %7.1f M/s, ratio %.1fx\n", count / t_fast_tri / 1e6,
              count / t_base_tri_only / 1e6, t_base_tri_only / t_fast_tri);
  return same ? 0 : 1;
}
