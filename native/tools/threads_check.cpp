// The multi-threaded entry points under ThreadSanitizer: DispC1 compress / decompress and the
// OMM baker on small inputs, asked for 1 to 4 threads (capped at the CPUs), every output
// compared with the one-thread one. Exit status 0 when all outputs agree (TSan itself reports
// any data race and makes the exit status non-zero with halt_on_error=1).
// tests/native/test_sanitizers.py runs it.
// Usage: threads_check [rounds]
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "microbake/bird_curve.h"
#include "microbake/dispc1.h"
#include "microbake/omm.h"

namespace mb = microbake;
namespace dispc1 = microbake::dispc1;
namespace omm = microbake::omm;

namespace {

uint32_t next(uint64_t& s) {  // a fixed pseudo-random sequence
  s = s * 6364136223846793005ull + 1442695040888963407ull;
  return uint32_t(s >> 33);
}

// An n x n quad grid, levels in bands one apart, smooth values with some noise.
struct Mesh {
  std::vector<uint32_t> indices;
  std::vector<uint8_t> levels;
  std::vector<uint16_t> values;
};

Mesh grid(uint32_t n, uint64_t seed) {
  Mesh m;
  for (uint32_t j = 0; j < n; ++j)
    for (uint32_t i = 0; i < n; ++i) {
      const uint32_t a = j * (n + 1) + i, b = a + 1, c = a + n + 2, d = a + n + 1;
      static constexpr uint8_t kBand[4] = {3, 4, 5, 4};  // by column: neighbours one level apart at most
      const uint8_t lv = kBand[(i / 3) % 4];
      m.indices.insert(m.indices.end(), {a, b, c, a, c, d});
      m.levels.insert(m.levels.end(), {lv, lv});
    }
  for (uint8_t lv : m.levels)
    for (uint32_t k = 0; k < mb::vertex_count(lv); ++k)
      m.values.push_back(uint16_t(1024 + (next(seed) % 64) + (k % 97) * 3));
  return m;
}

struct Compressed {
  std::vector<uint8_t> data;
  std::vector<uint32_t> offsets;
  std::vector<uint16_t> formats, min_max, decoded;
  bool operator==(const Compressed&) const = default;
};

Compressed compress(const Mesh& m, uint32_t threads) {
  const uint32_t t = uint32_t(m.levels.size());
  Compressed c;
  c.data.resize(dispc1::compressed_bound(m.levels.data(), t, 0));
  c.offsets.resize(t);
  c.formats.resize(t);
  c.min_max.resize(2 * size_t(t));
  c.decoded.resize(m.values.size());
  const dispc1::MeshInput in{t, m.indices.data(), m.levels.data(), m.values.data(), nullptr, dispc1::Layout::BirdCurve};
  const dispc1::CompressOptions opt{45.0f, -1, 0, 0, threads, dispc1::Strategy::Optimized};
  const dispc1::MeshOutput out{c.data.data(),    c.data.size(),    c.offsets.data(),
                               c.formats.data(), c.min_max.data(), c.decoded.data()};
  const dispc1::MeshResult r = dispc1::compress_mesh(in, opt, out, nullptr, 0);
  if (r.status != dispc1::MeshStatus::Ok) std::exit((std::fprintf(stderr, "compress failed\n"), 3));
  c.data.resize(r.data_size);
  return c;
}

std::vector<uint16_t> decompress(const Mesh& m, const Compressed& c, uint32_t threads) {
  std::vector<uint16_t> v(m.values.size());
  dispc1::decompress_mesh(uint32_t(m.levels.size()), m.levels.data(), c.data.data(), c.offsets.data(), c.formats.data(),
                          dispc1::Layout::BirdCurve, nullptr, v.data(), threads);
  return v;
}

struct Baked {
  std::vector<uint8_t> array, descriptors;
  std::vector<int32_t> indices;
  bool operator==(const Baked&) const = default;
};

Baked bake(uint32_t threads, uint32_t tris, uint64_t seed) {
  const uint32_t w = 64, h = 64;
  std::vector<uint8_t> alpha(size_t(w) * h);
  for (uint32_t y = 0; y < h; ++y)
    for (uint32_t x = 0; x < w; ++x) alpha[size_t(y) * w + x] = uint8_t((x * x + y * 3) % 256 > 128 ? 255 : 0);
  std::vector<float> uvs;
  std::vector<uint32_t> idx;
  std::vector<uint8_t> levels;
  for (uint32_t t = 0; t < tris; ++t) {
    for (int c = 0; c < 3; ++c) {
      uvs.push_back(float(next(seed) % 1000) / 900.0f);
      uvs.push_back(float(next(seed) % 1000) / 900.0f);
      idx.push_back(3 * t + c);
    }
    levels.push_back(uint8_t(tris == 1 ? 9 : 2 + t % 5));
  }
  omm::Image img{w, h, nullptr, alpha.data()};
  const omm::BakeInput in{tris, idx.data(), 3 * tris, uvs.data(), levels.data(), &img, 1};
  omm::BakeOptions opt;
  opt.threads = threads;
  Baked b;
  b.array.resize(omm::array_bound(levels.data(), tris, opt.format));
  b.descriptors.resize(8 * size_t(tris));
  b.indices.resize(tris);
  uint64_t progress[2] = {0, 0};
  const omm::BakeOutput out{b.array.data(), b.array.size(), b.descriptors.data(), b.indices.data(), progress};
  const omm::BakeResult r = omm::bake(in, opt, out);
  if (r.status != omm::BakeStatus::Ok) std::exit((std::fprintf(stderr, "bake failed\n"), 3));
  b.array.resize(r.array_size);
  b.descriptors.resize(8 * size_t(r.omm_count));
  return b;
}

}  // namespace

int main(int argc, char** argv) {
  const int rounds = argc > 1 ? std::atoi(argv[1]) : 3;
  int failures = 0;
  for (int round = 0; round < rounds; ++round) {
    const Mesh m = grid(12, uint64_t(round) + 1);
    const Compressed one = compress(m, 1);
    const std::vector<uint16_t> dec_one = decompress(m, one, 1);
    for (uint32_t threads = 2; threads <= 4; ++threads) {
      if (!(compress(m, threads) == one)) ++failures, std::fprintf(stderr, "compress differs at %u threads\n", threads);
      if (decompress(m, one, threads) != dec_one)
        ++failures, std::fprintf(stderr, "decompress differs at %u threads\n", threads);
    }
    for (const uint32_t tris : {1u, 300u}) {
      const Baked b1 = bake(1, tris, uint64_t(round) * 7 + tris);
      for (uint32_t threads = 2; threads <= 4; ++threads)
        if (!(bake(threads, tris, uint64_t(round) * 7 + tris) == b1))
          ++failures, std::fprintf(stderr, "bake of %u triangles differs at %u threads\n", tris, threads);
    }
  }
  std::printf("%d rounds, %d differences\n", rounds, failures);
  return failures ? 1 : 0;
}
