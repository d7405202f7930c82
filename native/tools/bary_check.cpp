// bary_check FILE...: validates each file with the native core and prints one JSON line per
// file: {"file": ..., "problems": [[code, severity, property, group, triangle], ...]}.
// Built with the sanitizers, it lets the Python vector tests run the parser under ASan/UBSan.
#include <cstdio>
#include <fstream>
#include <iterator>
#include <vector>

#include "microbake/bary.h"

namespace bary = microbake::bary;

int main(int argc, char** argv) {
  int status = 0;
  for (int i = 1; i < argc; ++i) {
    std::ifstream f(argv[i], std::ios::binary);
    if (!f) {
      std::fprintf(stderr, "bary_check: cannot read %s\n", argv[i]);
      status = 2;
      continue;
    }
    const std::vector<uint8_t> data((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    bary::FileLayout layout;
    const size_t n = bary::validate(data.data(), data.size(), nullptr, &layout, nullptr, 0);
    std::vector<bary::Problem> problems(n);
    bary::validate(data.data(), data.size(), nullptr, &layout, problems.data(), problems.size());
    std::printf("{\"file\": \"%s\", \"problems\": [", argv[i]);
    char message[512];
    for (size_t k = 0; k < n; ++k) {
      const auto& p = problems[k];
      bary::format_problem(p, message, sizeof(message));
      std::printf("%s[\"%s\", %u, %d, %lld, %lld]", k ? ", " : "", bary::problem_code_name(p.code),
                  unsigned(p.severity), p.property, (long long)p.group, (long long)p.triangle);
    }
    std::printf("]}\n");
  }
  return status;
}
