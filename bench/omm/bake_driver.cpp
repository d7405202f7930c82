// Minimal driver of omm::bake over raw inputs (DIR/uv.f32, indices.u32, texture.u8 or texture.f32), for
// bench/omm/compare.sh: prints the best wall and CPU time of REPEAT calls and a hash of the outputs.
//   bake_driver DIR WIDTH HEIGHT LEVEL FORMAT REPEAT THREADS [CUTOFF GE LINEAR ADDRESS]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fstream>
#include <string>
#include <vector>

#include "microbake/omm.h"
using namespace microbake::omm;
template <class T>
std::vector<T> rd(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  std::vector<char> b((std::istreambuf_iterator<char>(f)), {});
  std::vector<T> v(b.size() / sizeof(T));
  memcpy(v.data(), b.data(), b.size());
  return v;
}
int main(int argc, char** argv) {
  std::string d = argv[1];
  uint32_t w = atoi(argv[2]), h = atoi(argv[3]), lv = atoi(argv[4]), fmt = atoi(argv[5]), rep = atoi(argv[6]),
           th = atoi(argv[7]);
  auto uv = rd<float>(d + "/uv.f32");
  auto idx = rd<uint32_t>(d + "/indices.u32");
  auto tex = rd<uint8_t>(d + "/texture.u8");
  uint32_t T = idx.size() / 3;
  std::vector<uint8_t> levels(T, lv);
  Image img;
  img.width = w;
  img.height = h;
  std::vector<float> texf = rd<float>(d + "/texture.f32");
  if (!texf.empty())
    img.alpha = texf.data();
  else
    img.alpha_u8 = tex.data();
  BakeInput in;
  in.triangle_count = T;
  in.indices = idx.data();
  in.vertex_count = uv.size() / 2;
  in.uvs = uv.data();
  in.levels = levels.data();
  in.images = &img;
  in.image_count = 1;
  BakeOptions o;
  o.format = fmt == 2 ? Format::TwoState : Format::FourState;
  o.threads = th;
  if (argc > 8) o.cutoff = atof(argv[8]);
  if (argc > 9) o.compare = atoi(argv[9]) ? Compare::GreaterEqual : Compare::Greater;
  if (argc > 10) o.filter = atoi(argv[10]) ? Filter::Linear : Filter::Nearest;
  if (argc > 11) o.address_u = o.address_v = Address(atoi(argv[11]));
  uint64_t cap = array_bound(levels.data(), T, o.format);
  std::vector<uint8_t> arr(cap), desc(8 * T);
  std::vector<int32_t> oi(T);
  BakeOutput out;
  out.array = arr.data();
  out.array_capacity = cap;
  out.descriptors = desc.data();
  out.indices = oi.data();
  double best = 1e9, bestc = 1e9;
  BakeResult r;
  auto cpu = [] {
    timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
  };
  for (uint32_t k = 0; k < rep; ++k) {
    auto t0 = std::chrono::steady_clock::now();
    double c0 = cpu();
    r = bake(in, o, out);
    auto t1 = std::chrono::steady_clock::now();
    double c1 = cpu();
    best = std::min(best, std::chrono::duration<double, std::milli>(t1 - t0).count());
    bestc = std::min(bestc, c1 - c0);
  }
  uint64_t hsh = 1469598103934665603ull;
  auto mix = [&](const uint8_t* p, size_t n) {
    for (size_t i = 0; i < n; ++i) hsh = (hsh ^ p[i]) * 1099511628211ull;
  };
  mix(arr.data(), r.array_size);
  mix(desc.data(), 8 * r.omm_count);
  mix((const uint8_t*)oi.data(), 4 * T);
  printf("%8.3f ms cpu %8.3f  hash %016llx  states %llu %llu %llu %llu\n", best, bestc, (unsigned long long)hsh,
         (unsigned long long)r.states[0], (unsigned long long)r.states[1], (unsigned long long)r.states[2],
         (unsigned long long)r.states[3]);
}
