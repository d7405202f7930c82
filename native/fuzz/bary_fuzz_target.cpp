// libFuzzer target for the .bary parser: validate any input, then re-serialize every
// property the validator located and validate that image too. Crashes and sanitizer reports
// are the failures, and so is a file without any problem that does not re-serialize to its
// own bytes when its properties are all standard and in canonical order.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "microbake/bary.h"

namespace bary = microbake::bary;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  bary::FileLayout layout;
  bary::Problem problems[16];
  const size_t found = bary::validate(data, size, nullptr, &layout, problems, 16);
  for (size_t i = 0; i < found && i < 16; ++i) {
    const auto& p = problems[i];
    char message[256];
    bary::format_problem(p, message, sizeof(message));
  }
  if (!layout.readable) return 0;

  std::vector<bary::PropertyInput> props;
  int64_t last_table_index = -1;
  bool canonical = true;
  for (const bary::StdProperty sp : bary::kCanonicalOrder) {
    const uint32_t i = uint32_t(sp);
    const bary::PropertySpan& s = layout.std[i];
    if (s.table_index < 0) continue;
    canonical = canonical && s.table_index > last_table_index;
    last_table_index = s.table_index;
    const uint32_t a = s.payload_alignment;
    bary::PropertyInput in{};
    in.id = bary::kStdPropertyIds[i];
    in.info = data + s.offset;
    in.info_size = bary::std_property_info_size(sp);
    if (s.payload_offset - s.offset < in.info_size) in.info_size = 0;
    in.payload_alignment = (a != 0 && (a & (a - 1)) == 0) ? a : 1;
    in.payload = data + s.payload_offset;
    in.payload_size = s.payload_length;
    props.push_back(in);
  }
  bary::WriteStatus st;
  const uint64_t n = bary::serialized_size(props.data(), props.size(), &st);
  if (st != bary::WriteStatus::Ok || n > (uint64_t(1) << 20)) return 0;  // huge alignments: keep runs fast
  std::vector<uint8_t> out(n);
  uint64_t written = 0;
  if (bary::serialize(props.data(), props.size(), out.data(), out.size(), &written) != bary::WriteStatus::Ok)
    std::abort();
  bary::validate(out.data(), out.size(), nullptr, nullptr, problems, 16);
  const bool all_standard = layout.property_count == props.size();
  if (found == 0 && canonical && all_standard && (out.size() != size || std::memcmp(out.data(), data, size) != 0))
    std::abort();  // a clean file must re-serialize to itself
  return 0;
}
