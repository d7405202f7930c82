// microbake._native, .bary part: the validator (every problem, the file layout), the
// property table, the deterministic serializer, the standard property names and ids.
#include "microbake/bary.h"

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <string>
#include <tuple>
#include <vector>

#include "bindings.h"
#include "common.h"

namespace microbake::binding {
namespace {

using namespace nb::literals;
namespace bary = microbake::bary;

using Uuid4 = std::tuple<uint32_t, uint32_t, uint32_t, uint32_t>;

Uuid4 uuid_tuple(const bary::Uuid& u) {
  return {u.words[0], u.words[1], u.words[2], u.words[3]};
}

nb::tuple span_tuple(const bary::PropertySpan& s) {
  return nb::make_tuple(s.table_index, s.offset, s.length, s.payload_offset, s.payload_length, s.payload_alignment);
}

nb::tuple validate(Bytes data) {
  bary::FileLayout layout;
  std::vector<bary::Problem> problems(64);
  size_t n = bary::validate(data.data(), data.shape(0), nullptr, &layout, problems.data(), problems.size());
  if (n > problems.size()) {
    problems.resize(n);
    n = bary::validate(data.data(), data.shape(0), nullptr, &layout, problems.data(), problems.size());
  }
  nb::list out;
  char message[512];
  for (size_t i = 0; i < n; ++i) {
    const bary::Problem& p = problems[i];
    bary::format_problem(p, message, sizeof(message));
    out.append(nb::make_tuple(uint32_t(p.code), bary::problem_code_name(p.code), uint32_t(p.severity), p.property,
                              p.table_index, p.group, p.triangle, p.value, p.expected, std::string(message)));
  }
  nb::dict spans, infos;
  for (uint32_t i = 0; i < bary::kStdPropertyCount; ++i) {
    const char* name = bary::std_property_name(bary::StdProperty(i));
    spans[name] = span_tuple(layout.std[i]);
    const auto& e = layout.element_info[i];
    infos[name] = nb::make_tuple(e.element_format, e.element_count, e.element_byte_size, e.element_byte_alignment);
  }
  const auto& vi = layout.values_info;
  nb::dict lay;
  lay["readable"] = bool(layout.readable);
  lay["total_byte_size"] = layout.header.total_byte_size;
  lay["property_count"] = layout.property_count;
  lay["spans"] = spans;
  lay["element_info"] = infos;
  lay["values_info"] = nb::make_tuple(vi.value_format, vi.value_layout, vi.value_frequency, vi.value_count,
                                      vi.value_byte_size, vi.value_byte_alignment);
  lay["group_count"] = layout.group_count;
  lay["triangle_count"] = layout.triangle_count;
  return nb::make_tuple(lay, out);
}

nb::list property_table(Bytes data) {
  nb::list out;
  bary::PropertyInfo pi;
  for (uint64_t i = 0; bary::read_property_info(data.data(), data.shape(0), i, &pi); ++i)
    out.append(nb::make_tuple(uuid_tuple(pi.id), pi.byte_offset, pi.byte_length, pi.supercompression_scheme,
                              bary::find_std_property(pi.id)));
  return out;
}

// properties: [(uuid4, info bytes, payload alignment, payload bytes)]
// properties: [(uuid4, info bytes, payload alignment, payload bytes)]
nb::bytes serialize(const std::vector<std::tuple<Uuid4, Bytes, uint32_t, Bytes>>& properties) {
  std::vector<bary::PropertyInput> in(properties.size());
  for (size_t i = 0; i < properties.size(); ++i) {
    const auto& [id, info, align, payload] = properties[i];
    auto& p = in[i];
    p.id = {{std::get<0>(id), std::get<1>(id), std::get<2>(id), std::get<3>(id)}};
    p.info = info.data();
    if (info.shape(0) > UINT32_MAX) throw nb::value_error("info struct too large");
    p.info_size = uint32_t(info.shape(0));
    p.payload_alignment = align;
    p.payload = payload.data();
    p.payload_size = payload.shape(0);
  }
  bary::WriteStatus st;
  const uint64_t size = bary::serialized_size(in.data(), in.size(), &st);
  switch (st) {
    case bary::WriteStatus::Ok: break;
    case bary::WriteStatus::DuplicateStandard:
      raise_error("InputError", st, "a standard .bary property is given twice");
    case bary::WriteStatus::BadAlignment: raise_error("InputError", st, "payload alignment must be a power of two");
    default: raise_error("InputError", st, "the .bary file would be too large");
  }
  std::string out(size, '\0');
  uint64_t written = 0;
  st = bary::serialize(in.data(), in.size(), reinterpret_cast<uint8_t*>(out.data()), out.size(), &written);
  if (st != bary::WriteStatus::Ok || written != size)
    raise_error("MicrobakeError", st, "serialization wrote another size than serialized_size() gave");
  return nb::bytes(out.data(), out.size());
}

}  // namespace

void bind_bary(nb::module_& m) {
  nb::enum_<bary::WriteStatus>(m, "BaryWriteStatus", nb::is_arithmetic(),
                               "bary::WriteStatus: why a serialization failed")
      .value("Ok", bary::WriteStatus::Ok)
      .value("BufferTooSmall", bary::WriteStatus::BufferTooSmall)
      .value("DuplicateStandard", bary::WriteStatus::DuplicateStandard)
      .value("BadAlignment", bary::WriteStatus::BadAlignment)
      .value("TooLarge", bary::WriteStatus::TooLarge);
  nb::list names, ids, order;
  for (uint32_t i = 0; i < bary::kStdPropertyCount; ++i) {
    names.append(bary::std_property_name(bary::StdProperty(i)));
    ids.append(uuid_tuple(bary::kStdPropertyIds[i]));
    order.append(uint32_t(bary::kCanonicalOrder[i]));
  }
  m.attr("STD_PROPERTY_NAMES") = nb::tuple(names);
  m.attr("STD_PROPERTY_IDS") = nb::tuple(ids);
  m.attr("CANONICAL_ORDER") = nb::tuple(order);
  m.def(
      "std_property_info_size",
      [](uint32_t p) {
        check_index(p, bary::kStdPropertyCount, "property");
        return bary::std_property_info_size(bary::StdProperty(p));
      },
      "property"_a);
  m.def(
      "std_property_element_size",
      [](uint32_t p) {
        check_index(p, bary::kStdPropertyCount, "property");
        return bary::std_property_element_size(bary::StdProperty(p));
      },
      "property"_a);
  m.def("bary_validate", &validate, "data"_a);
  m.def("bary_property_table", &property_table, "data"_a);
  m.def("bary_serialize", &serialize, "properties"_a);
}

}  // namespace microbake::binding
