// DispC1 mesh compressor speed from C++ (no binding): an n x n quad grid at one level, white
// noise / smooth / detail displacement as a function of position (as bench/dispc1/bench.py),
// minimum PSNR 50 dB, one thread, best of `reps` calls. bench/run_dispc1_compare.sh builds it
// against an older commit too and runs both interleaved.
// Usage: bench_dispc1_mesh GRID LEVEL noise|smooth|detail reference|optimized [REPS]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "microbake/bird_curve.h"
#include "microbake/dispc1.h"

namespace mb = microbake;
namespace dispc1 = microbake::dispc1;

int main(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr, "usage: %s GRID LEVEL noise|smooth|detail reference|optimized [REPS]\n", argv[0]);
    return 2;
  }
  const uint32_t n = uint32_t(std::atoi(argv[1])), level = uint32_t(std::atoi(argv[2]));
  const char* kind = argv[3];
  const auto strategy =
      std::strcmp(argv[4], "reference") == 0 ? dispc1::Strategy::Reference : dispc1::Strategy::Optimized;
  const int reps = argc > 5 ? std::atoi(argv[5]) : 20;
  std::vector<uint32_t> indices;
  std::vector<uint8_t> levels;
  std::vector<uint16_t> values;
  const uint32_t m = 1u << level;
  for (uint32_t j = 0; j < n; ++j)
    for (uint32_t i = 0; i < n; ++i) {
      const uint32_t a = j * (n + 1) + i, b = a + 1, c = (j + 1) * (n + 1) + i + 1, d = (j + 1) * (n + 1) + i;
      const uint32_t tris[2][3] = {{a, b, c}, {a, c, d}};
      for (const auto& t : tris) {
        indices.insert(indices.end(), t, t + 3);
        levels.push_back(uint8_t(level));
        for (uint32_t k = 0; k < mb::vertex_count(level); ++k) {
          const auto p = mb::bird_vertex(k, level);
          const uint32_t wgt[3] = {m - p.u - p.v, p.u, p.v};
          int64_t px = 0, py = 0;
          for (int e = 0; e < 3; ++e)
            px += int64_t(wgt[e]) * (t[e] % (n + 1)), py += int64_t(wgt[e]) * (t[e] / (n + 1));
          const double x = double(px) / (m * n), y = double(py) / (m * n);
          const int64_t ix = px * (32 / m), iy = py * (32 / m);
          double v = 1024 + 500 * std::sin(2 * M_PI * (1.3 * x + 0.2)) * std::cos(2 * M_PI * 1.1 * y) +
                     250 * std::sin(2 * M_PI * (2.7 * x + 3.1 * y));
          if (std::strcmp(kind, "detail") == 0)
            v += 60 * std::sin(2 * M_PI * 37 * x) * std::sin(2 * M_PI * 41 * y) +
                 double((ix * 92821 + iy * 68917) % 9) - 4;
          if (std::strcmp(kind, "noise") == 0) v = double(((ix * 73856093) ^ (iy * 19349663)) % 2048);
          values.push_back(uint16_t(std::clamp(std::lround(v), 0l, 2047l)));
        }
      }
    }
  const uint32_t tris = uint32_t(levels.size());
  const dispc1::MeshInput in{tris, indices.data(), levels.data(), values.data(), nullptr, dispc1::Layout::BirdCurve};
  const dispc1::CompressOptions opt{50.0f, -1, 0, 0, 1, strategy};
  const uint64_t bound = dispc1::compressed_bound(levels.data(), tris, 0);
  std::vector<uint8_t> data(bound);
  std::vector<uint32_t> offsets(tris);
  std::vector<uint16_t> formats(tris), min_max(2 * size_t(tris));
  const dispc1::MeshOutput out{data.data(), bound, offsets.data(), formats.data(), min_max.data(), nullptr};
  double best = 1e9;
  dispc1::MeshResult r{};
  for (int k = 0; k < reps; ++k) {
    const auto t0 = std::chrono::steady_clock::now();
    r = dispc1::compress_mesh(in, opt, out, nullptr, 0);
    best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  std::printf("%ux%u L%u %-6s %-9s %8.3f ms  %7.1f M utri/s  %llu bytes\n", n, n, level, kind, argv[4], best * 1e3,
              double(tris) * (1u << (2 * level)) / best / 1e6, (unsigned long long)r.data_size);
  return r.status == dispc1::MeshStatus::Ok ? 0 : 1;
}
