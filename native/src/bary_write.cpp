// The .bary serializer: one deterministic byte image for a set of properties.
#include <cstring>

#include "microbake/bary.h"

namespace microbake::bary {
namespace {

constexpr uint64_t kMaxFile = uint64_t(1) << 63;

uint64_t pad_to(uint64_t x, uint64_t a) {
  return (a - x % a) % a;
}

// Calls fn(property) in canonical order: the standard properties by kCanonicalOrder, then
// the unknown ones in input order. O(19 n), no allocation.
template <class Fn>
void for_each_in_order(const PropertyInput* props, size_t count, Fn&& fn) {
  for (const StdProperty sp : kCanonicalOrder)
    for (size_t i = 0; i < count; ++i)
      if (find_std_property(props[i].id) == int32_t(sp)) fn(props[i]);
  for (size_t i = 0; i < count; ++i)
    if (find_std_property(props[i].id) < 0) fn(props[i]);
}

WriteStatus check(const PropertyInput* props, size_t count) {
  bool seen[kStdPropertyCount] = {};
  for (size_t i = 0; i < count; ++i) {
    const uint32_t a = props[i].payload_alignment;
    if (a == 0 || (a & (a - 1)) != 0) return WriteStatus::BadAlignment;
    const int32_t s = find_std_property(props[i].id);
    if (s >= 0) {
      if (seen[s]) return WriteStatus::DuplicateStandard;
      seen[s] = true;
    }
  }
  return WriteStatus::Ok;
}

uint64_t property_length(const PropertyInput& p) {
  return p.info_size + pad_to(p.info_size, p.payload_alignment) + p.payload_size;
}

}  // namespace

uint64_t serialized_size(const PropertyInput* props, size_t count, WriteStatus* status) {
  WriteStatus st = check(props, count);
  uint64_t end = sizeof(Header) + uint64_t(count) * sizeof(PropertyInfo);
  if (st == WriteStatus::Ok)
    for_each_in_order(props, count, [&](const PropertyInput& p) {
      if (st != WriteStatus::Ok) return;
      if (p.payload_size > kMaxFile || end > kMaxFile - property_length(p) - 4) {
        st = WriteStatus::TooLarge;
        return;
      }
      end = (end + 3) / 4 * 4 + property_length(p);
    });
  if (status) *status = st;
  return st == WriteStatus::Ok ? end : 0;
}

WriteStatus serialize(const PropertyInput* props, size_t count, uint8_t* out, uint64_t out_capacity,
                      uint64_t* written) {
  WriteStatus st;
  const uint64_t total = serialized_size(props, count, &st);
  if (written) *written = st == WriteStatus::Ok ? total : 0;
  if (st != WriteStatus::Ok) return st;
  if (out_capacity < total || !out) return WriteStatus::BufferTooSmall;
  std::memset(out, 0, total);

  Header h{};
  std::memcpy(h.magic, kMagic, sizeof(kMagic));
  h.total_byte_size = total;
  h.property_info_offset = sizeof(Header);
  h.property_info_length = uint64_t(count) * sizeof(PropertyInfo);
  std::memcpy(out, &h, sizeof(h));

  uint64_t running = sizeof(Header) + h.property_info_length;
  uint64_t entry = 0;
  for_each_in_order(props, count, [&](const PropertyInput& p) {
    running = (running + 3) / 4 * 4;
    PropertyInfo pi{};
    pi.id = p.id;
    pi.byte_offset = running;
    pi.byte_length = property_length(p);
    std::memcpy(out + sizeof(Header) + entry * sizeof(PropertyInfo), &pi, sizeof(pi));
    if (p.info_size) std::memcpy(out + running, p.info, p.info_size);
    const uint64_t payload_at = running + p.info_size + pad_to(p.info_size, p.payload_alignment);
    if (p.payload_size) std::memcpy(out + payload_at, p.payload, p.payload_size);
    running += pi.byte_length;
    ++entry;
  });
  return WriteStatus::Ok;
}

}  // namespace microbake::bary
