// DispC1 block codec speed: encode_block (reference and optimized) and decode_block on 2000
// lvl5 blocks of smooth + detail data, best of 5 rounds. bench/run_dispc1_blocks.sh runs it.
// Usage: bench_dispc1 [reference|optimized|decode|parallel] [rounds] (default: all, 5 rounds);
// `parallel` encodes independent blocks on 1 and then 2 threads: the ceiling of what two
// threads can give on this machine, with no shared work at all.
// one part with 1 round is what to hand to `valgrind --tool=callgrind` for instruction counts.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <thread>
#include <vector>

#include "microbake/bird_curve.h"
#include "microbake/dispc1.h"

namespace mb = microbake;
namespace dispc1 = microbake::dispc1;

int main(int argc, char** argv) {
  const char* only = argc > 1 ? argv[1] : "";
  const int rounds = argc > 2 ? std::atoi(argv[2]) : 5;
  auto wanted = [only](const char* part) { return !*only || std::strcmp(only, part) == 0; };
  const uint32_t level = 5, count = mb::vertex_count(level), blocks = 2000;
  std::vector<uint16_t> values(size_t(blocks) * count);
  for (uint32_t b = 0; b < blocks; ++b)
    for (uint32_t i = 0; i < count; ++i) {
      const auto p = mb::bird_vertex(i, level);
      const double x = p.u / 32.0 + b * 0.01, y = p.v / 32.0;
      values[size_t(b) * count + i] = uint16_t(1024 + 600 * std::sin(3 * x) * std::cos(2 * y) +
                                               40 * std::sin(40 * x) * std::sin(37 * y) + (i * 7 % 9) - 4);
    }
  std::vector<uint8_t> data(size_t(blocks) * 128);
  uint16_t dec[561];
  for (const auto strategy : {dispc1::Strategy::Reference, dispc1::Strategy::Optimized}) {
    const bool is_ref = strategy == dispc1::Strategy::Reference;
    if (!wanted(is_ref ? "reference" : "optimized") && !(std::strcmp(only, "decode") == 0 && is_ref)) continue;
    double best = 1e9;
    uint64_t sse = 0;
    for (int round = 0; round < rounds; ++round) {
      sse = 0;
      const auto t0 = std::chrono::steady_clock::now();
      for (uint32_t b = 0; b < blocks; ++b)
        sse += dispc1::encode_block(dispc1::BlockFormat::Lvl5Pack1024, level, &values[size_t(b) * count], strategy,
                                    &data[size_t(b) * 128], dec);
      best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / blocks);
    }
    std::printf("encode %-9s %6.2f us/block  %7.1f M utri/s  sse %llu\n",
                strategy == dispc1::Strategy::Reference ? "reference" : "optimized", best * 1e6, 1024 / best / 1e6,
                (unsigned long long)sse);
  }
  if (wanted("parallel")) {
    double one = 0;
    for (const uint32_t threads : {1u, 2u}) {
      double best = 1e9;
      for (int round = 0; round < rounds; ++round) {
        std::atomic<uint32_t> next{0};
        auto work = [&] {
          uint16_t out[561];
          for (uint32_t b; (b = next.fetch_add(16)) < blocks;)
            for (uint32_t k = b; k < std::min(blocks, b + 16); ++k)
              dispc1::encode_block(dispc1::BlockFormat::Lvl5Pack1024, level, &values[size_t(k) * count],
                                   dispc1::Strategy::Optimized, &data[size_t(k) * 128], out);
        };
        const auto t0 = std::chrono::steady_clock::now();
        std::vector<std::thread> pool;
        for (uint32_t t = 1; t < threads; ++t) pool.emplace_back(work);
        work();
        for (auto& t : pool) t.join();
        best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      }
      if (threads == 1) one = best;
      std::printf("independent blocks, %u thread(s): %7.1f M utri/s  (x%.2f)\n", threads, blocks * 1024 / best / 1e6,
                  one / best);
    }
  }
  if (!wanted("decode")) return 0;
  double best = 1e9;
  uint64_t sink = 0;
  for (int round = 0; round < rounds; ++round) {
    const auto t0 = std::chrono::steady_clock::now();
    for (uint32_t b = 0; b < blocks; ++b) {
      dispc1::decode_block(dispc1::BlockFormat::Lvl5Pack1024, 5, &data[size_t(b) * 128], dec);
      sink += dec[b % count];
    }
    best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / blocks);
  }
  std::printf("decode           %6.2f us/block  %7.1f M utri/s  (%llu)\n", best * 1e6, 1024 / best / 1e6,
              (unsigned long long)(sink & 1));
  return 0;
}
