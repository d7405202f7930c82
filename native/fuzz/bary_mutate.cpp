// bary_mutate COUNT SEED FILE...: COUNT random mutations of the given seed files fed to the
// fuzz target, for machines without libFuzzer (the sanitizer build catches the bugs). A
// mutation flips, sets or copies 1..8 bytes, truncates, or patches a u32/u64 field with a
// boundary value; the PRNG is seeded, so a run is reproducible.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {
struct Rng {
  uint64_t s;
  uint64_t next() {  // splitmix64
    uint64_t z = (s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  uint64_t below(uint64_t n) { return n ? next() % n : 0; }
};

void mutate(std::vector<uint8_t>& b, Rng& r) {
  static const uint64_t kBoundary[] = {0,
                                       1,
                                       2,
                                       3,
                                       4,
                                       7,
                                       8,
                                       15,
                                       16,
                                       40,
                                       63,
                                       64,
                                       127,
                                       128,
                                       255,
                                       2047,
                                       2048,
                                       0xFFFF,
                                       0x7FFFFFFF,
                                       0xFFFFFFFF,
                                       0xFFFFFFFFFFFFFFFFull,
                                       0x8000000000000000ull};
  const int steps = 1 + int(r.below(4));
  for (int k = 0; k < steps && !b.empty(); ++k) {
    switch (r.below(6)) {
      case 0: b[r.below(b.size())] ^= uint8_t(1u << r.below(8)); break;
      case 1: b[r.below(b.size())] = uint8_t(r.next()); break;
      case 2: {  // patch an aligned u32 with a boundary value or a small delta
        if (b.size() < 4) break;
        const size_t at = r.below(b.size() / 4) * 4;
        uint32_t v;
        std::memcpy(&v, &b[at], 4);
        v = r.below(2) ? uint32_t(kBoundary[r.below(std::size(kBoundary))]) : v + uint32_t(int(r.below(9)) - 4);
        std::memcpy(&b[at], &v, 4);
        break;
      }
      case 3: {  // patch an aligned u64
        if (b.size() < 8) break;
        const size_t at = r.below(b.size() / 8) * 8;
        const uint64_t v = kBoundary[r.below(std::size(kBoundary))];
        std::memcpy(&b[at], &v, 8);
        break;
      }
      case 4: b.resize(r.below(b.size() + 1)); break;
      default: {  // copy a run of bytes elsewhere
        const size_t n = 1 + r.below(8);
        if (b.size() <= n) break;
        const size_t from = r.below(b.size() - n), to = r.below(b.size() - n);
        std::memmove(&b[to], &b[from], n);
        break;
      }
    }
  }
}
}  // namespace

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: bary_mutate COUNT SEED FILE...\n");
    return 2;
  }
  const uint64_t count = std::strtoull(argv[1], nullptr, 10);
  Rng rng{std::strtoull(argv[2], nullptr, 10)};
  std::vector<std::vector<uint8_t>> seeds;
  for (int i = 3; i < argc; ++i) {
    std::ifstream f(argv[i], std::ios::binary);
    if (!f) {
      std::fprintf(stderr, "bary_mutate: cannot read %s\n", argv[i]);
      return 2;
    }
    seeds.emplace_back(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
  }
  std::vector<uint8_t> buf;
  for (uint64_t i = 0; i < count; ++i) {
    buf = seeds[rng.below(seeds.size())];
    mutate(buf, rng);
    LLVMFuzzerTestOneInput(buf.data(), buf.size());
  }
  std::printf("bary_mutate: %llu mutations, no crash\n", (unsigned long long)count);
  return 0;
}
