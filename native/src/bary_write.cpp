// The .bary serializer: one deterministic byte image for a set of properties.
#include <cstring>

#include "microbake/bary.h"

namespace microbake::bary {
namespace {

constexpr uint64_t kMaxFile = uint64_t(1) << 63;

uint64_t pad_to(uint64_t x, uint64_t a) { return (a - x % a) % a; }

// Canonical position of a property: standard ones by kCanonicalOrder, unknown ones after
// them in input order.
uint64_t rank(const PropertyInput& p, size_t index) {
  const int32_t s = find_std_property(p.id);
  if (s >= 0)
    for (uint32_t i = 0; i < kStdPropertyCount; ++i)
      if (int32_t(kCanonicalOrder[i]) == s) return i;
  return kStdPropertyCount + index;
}

// The property at canonical position `slot`, or -1: a linear scan keeps the writer free of
// allocations (property counts are tiny).
int64_t at_slot(const PropertyInput* props, size_t count, uint64_t slot) {
  for (size_t i = 0; i < count; ++i)
    if (rank(props[i], i) == slot) return int64_t(i);
  return -1;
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
  for (size_t i = 0; st == WriteStatus::Ok && i < count; ++i) {
    if (props[i].payload_size > kMaxFile || end > kMaxFile - property_length(props[i]) - 4) {
      st = WriteStatus::TooLarge;
      break;
    }
    end = (end + 3) / 4 * 4 + property_length(props[i]);
  }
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
  for (uint64_t slot = 0; entry < count; ++slot) {
    const int64_t i = at_slot(props, count, slot);
    if (i < 0) continue;
    const PropertyInput& p = props[i];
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
  }
  return WriteStatus::Ok;
}

}  // namespace microbake::bary
