// The .bary reader and validator: NVIDIA's loader/validator rules plus Microbake's stricter
// checks (../shared/spec/bary.md, "Validation"). Every read is bounds-checked against the
// caller's buffer; every sum of file-controlled numbers is done in 64 bits from 32-bit
// fields, or checked against the buffer size first, so hostile input cannot overflow.
#include <algorithm>
#include <cstring>
#include <vector>

#include "microbake/bary.h"
#include "microbake/bird_curve.h"
#include "microbake/dispc1.h"

namespace microbake::bary {
namespace {

constexpr uint32_t kDispC1 = uint32_t(Format::DispC1_r11_unorm_block);
constexpr uint32_t kOpaC1 = uint32_t(Format::OpaC1_rx_uint_block);
constexpr uint32_t kR11Pack16 = uint32_t(Format::R11_unorm_pack16);
constexpr uint32_t kR11Packed = uint32_t(Format::R11_unorm_packed_align32);
constexpr int32_t kNone = -1;

Severity severity_of(ProblemCode c) {
  return uint16_t(c) >= 60 ? Severity::Strict : Severity::Error;
}

template <class T>
bool read_at(const uint8_t* data, size_t size, uint64_t offset, T* out) {
  if (offset > size || sizeof(T) > size - offset) return false;
  std::memcpy(out, data + offset, sizeof(T));
  return true;
}

uint64_t align_up(uint64_t x, uint64_t a) {
  return (x + (a - 1)) / a * a;
}
uint64_t pad_to(uint64_t x, uint64_t a) {
  return a == 0 ? 0 : (a - x % a) % a;
}
bool is_pow2(uint64_t a) {
  return a != 0 && (a & (a - 1)) == 0;
}

// Byte size of one element of a value format; 0 when the format is unknown.
uint32_t format_byte_size(uint32_t f) {
  switch (Format(f)) {
    case Format::R8_unorm:
    case Format::R8_uint:
    case Format::OpaC1_rx_uint_block:
    case Format::DispC1_r11_unorm_block: return 1;
    case Format::R16_unorm:
    case Format::R16_uint:
    case Format::R16_sint:
    case Format::R11_unorm_pack16: return 2;
    case Format::RG16_sfloat:
    case Format::R32_uint:
    case Format::R32_sint:
    case Format::R32_sfloat: return 4;
    case Format::RGB16_sfloat: return 6;
    case Format::RGBA16_sfloat:
    case Format::RG32_sfloat: return 8;
    case Format::RGB32_sfloat: return 12;
    case Format::RGBA32_sfloat: return 16;
    case Format::R11_unorm_packed_align32: return 1;  // a byte stream of densely packed 11-bit values
    default: return 0;
  }
}

bool is_displacement_format(uint32_t f) {
  switch (Format(f)) {
    case Format::R8_unorm:
    case Format::R16_unorm:
    case Format::R32_sfloat:
    case Format::R11_unorm_pack16:
    case Format::R11_unorm_packed_align32:
    case Format::DispC1_r11_unorm_block: return true;
    default: return false;
  }
}

struct AllowedFormat {
  Format format;
  uint32_t size;
  uint32_t alignment;
};

bool mesh_format_allowed(StdProperty p, const ElementInfo& e) {
  static constexpr AllowedFormat kVec[] = {{Format::RGB16_sfloat, 6, 4},
                                           {Format::RGBA16_sfloat, 8, 8},
                                           {Format::RGB32_sfloat, 12, 4},
                                           {Format::RGBA32_sfloat, 16, 16}};
  static constexpr AllowedFormat kBounds[] = {{Format::RG16_sfloat, 4, 4}, {Format::RG32_sfloat, 8, 8}};
  static constexpr AllowedFormat kIndices[] = {{Format::R32_uint, 4, 4}, {Format::R16_uint, 2, 4}};
  static constexpr AllowedFormat kMappings[] = {
      {Format::R32_uint, 4, 4}, {Format::R32_sint, 4, 4}, {Format::R16_uint, 2, 4}, {Format::R16_sint, 2, 4}};
  static constexpr AllowedFormat kFlags[] = {{Format::R8_uint, 1, 4}};
  const AllowedFormat* list = nullptr;
  size_t n = 0;
  switch (p) {
    case StdProperty::MeshDisplacementDirections:
    case StdProperty::MeshPositions: list = kVec, n = std::size(kVec); break;
    case StdProperty::MeshDisplacementDirectionBounds: list = kBounds, n = std::size(kBounds); break;
    case StdProperty::MeshTriangleIndices: list = kIndices, n = std::size(kIndices); break;
    case StdProperty::MeshTriangleMappings: list = kMappings, n = std::size(kMappings); break;
    case StdProperty::MeshTriangleFlags: list = kFlags, n = std::size(kFlags); break;
    default: return true;
  }
  for (size_t i = 0; i < n; ++i)
    if (uint32_t(list[i].format) == e.element_format && list[i].size == e.element_byte_size &&
        list[i].alignment == e.element_byte_alignment)
      return true;
  return false;
}

bool uuid_less(const Uuid& a, const Uuid& b) {
  return std::memcmp(&a, &b, sizeof(Uuid)) < 0;
}
bool uuid_equal(const Uuid& a, const Uuid& b) {
  return std::memcmp(&a, &b, sizeof(Uuid)) == 0;
}

class Validator {
 public:
  Validator(const uint8_t* data, size_t size, FileLayout* layout, Problem* out, size_t cap)
      : d_(data), size_(size), L_(*layout), out_(out), cap_(cap) {}

  size_t run() {
    std::memset(&L_, 0, sizeof(L_));
    for (auto& s : L_.std) s.table_index = kNone;
    if (!container()) return n_;
    content();
    return n_;
  }

 private:
  const uint8_t* d_;
  size_t size_;
  FileLayout& L_;
  Problem* out_;
  size_t cap_;
  size_t n_ = 0;
  size_t errors_ = 0;  // problems of Severity::Error so far

  void add(ProblemCode code, int32_t property = kNone, uint64_t value = 0, uint64_t expected = 0, int64_t group = -1,
           int64_t triangle = -1, int32_t table_index = kNone) {
    if (severity_of(code) == Severity::Error) ++errors_;
    if (n_ < cap_) {
      Problem& p = out_[n_];
      p.code = code;
      p.severity = severity_of(code);
      p.property = property;
      p.table_index = table_index;
      p.group = group;
      p.triangle = triangle;
      p.value = value;
      p.expected = expected;
    }
    ++n_;
  }
  void add_at(ProblemCode code, StdProperty p, uint64_t value = 0, uint64_t expected = 0) {
    add(code, int32_t(p), value, expected, -1, -1, span(p).table_index);
  }

  PropertySpan& span(StdProperty p) { return L_.std[uint32_t(p)]; }
  bool has(StdProperty p) const { return L_.std[uint32_t(p)].table_index >= 0; }

  void check_zero_bytes(uint64_t begin, uint64_t end, int32_t property, int32_t table_index) {
    end = std::min<uint64_t>(end, size_);
    for (uint64_t i = begin; i < end; ++i)
      if (d_[i] != 0) {
        add(ProblemCode::NonzeroPadding, property, i, 0, -1, -1, table_index);
        return;
      }
  }

  // ---- header and property table --------------------------------------------------------
  bool container() {
    if (size_ < sizeof(Header)) {
      add(ProblemCode::FileTooSmall, kNone, size_, sizeof(Header));
      return false;
    }
    Header& h = L_.header;
    std::memcpy(&h, d_, sizeof(Header));
    bool shape = std::memcmp(h.magic, kMagic, 6) == 0 && std::memcmp(h.magic + 11, kMagic + 11, 5) == 0;
    for (int i = 6; i < 11; ++i) shape = shape && h.magic[i] >= '0' && h.magic[i] <= '9';
    if (!shape) {
      add(ProblemCode::Magic);
      return false;
    }
    if (std::memcmp(h.magic + 6, kMagic + 6, 5) != 0) {
      uint64_t version = 0;
      for (int i = 6; i < 11; ++i) version = version * 10 + uint64_t(h.magic[i] - '0');
      add(ProblemCode::Version, kNone, version, 100);
      return false;
    }
    if (h.total_byte_size > size_) add(ProblemCode::FileSize, kNone, size_, h.total_byte_size);
    if (h.total_byte_size < size_) add(ProblemCode::TrailingBytes, kNone, size_ - h.total_byte_size, 0);

    const uint64_t toff = h.property_info_offset, tlen = h.property_info_length;
    if (toff != sizeof(Header)) add(ProblemCode::PropertyTable, kNone, toff, sizeof(Header));
    if (tlen % sizeof(PropertyInfo) != 0) add(ProblemCode::PropertyTable, kNone, tlen, align_up(tlen, 64));
    uint64_t count = tlen / sizeof(PropertyInfo);
    if (toff > size_ || tlen > size_ - toff) {
      add(ProblemCode::PropertyTable, kNone, toff + (tlen > size_ ? size_ : tlen), size_);
      count = toff > size_ ? 0 : (size_ - toff) / sizeof(PropertyInfo);
    }
    if (toff < sizeof(Header)) return false;  // a table overlapping the header cannot be read
    L_.readable = 1;
    L_.property_count = count;

    uint64_t running = toff + tlen;  // end of the table, or of the previous property
    std::vector<Uuid> unknown;
    bool seen[kStdPropertyCount] = {};
    for (uint64_t i = 0; i < count; ++i) {
      PropertyInfo pi;
      read_at(d_, size_, toff + i * sizeof(PropertyInfo), &pi);
      const int32_t ti = int32_t(std::min<uint64_t>(i, INT32_MAX));
      const int32_t sp = find_std_property(pi.id);
      const uint64_t expected = align_up(running, 4);
      if (pi.byte_offset != expected) {
        add(ProblemCode::PropertyOffset, sp, pi.byte_offset, expected, -1, -1, ti);
      } else {
        check_zero_bytes(running, expected, sp, ti);
      }
      bool inside = pi.byte_offset <= size_ && pi.byte_length <= size_ - pi.byte_offset;
      if (!inside) {
        add(ProblemCode::PropertyBounds, sp, pi.byte_offset, size_, -1, -1, ti);
        running = expected;
      } else {
        running = pi.byte_offset + pi.byte_length;
      }
      if (pi.supercompression_scheme != 0)
        add(ProblemCode::Supercompression, sp, pi.supercompression_scheme, 0, -1, -1, ti);
      if (pi.padding != 0 || pi.uncompressed_byte_length != 0 || pi.supercompression_global_offset != 0 ||
          pi.supercompression_global_length != 0)
        add(ProblemCode::PropertyReserved, sp, 0, 0, -1, -1, ti);
      if (sp >= 0) {
        PropertySpan& s = L_.std[sp];
        if (seen[sp]) {
          add(ProblemCode::DuplicateProperty, sp, uint64_t(ti), 0, -1, -1, ti);
        } else if (inside && pi.supercompression_scheme == 0) {
          s.table_index = ti;
          s.offset = pi.byte_offset;
          s.length = pi.byte_length;
          s.payload_offset = pi.byte_offset;
          s.payload_length = pi.byte_length;
          s.payload_alignment = 4;
        }
        seen[sp] = true;
      } else {
        unknown.push_back(pi.id);
      }
    }
    const uint64_t end = count ? running : toff + tlen;
    if (end != h.total_byte_size) add(ProblemCode::TotalSize, kNone, end, h.total_byte_size);
    std::sort(unknown.begin(), unknown.end(), uuid_less);
    for (size_t i = 1; i < unknown.size(); ++i)
      if (uuid_equal(unknown[i], unknown[i - 1]) && (i < 2 || !uuid_equal(unknown[i], unknown[i - 2])))
        add(ProblemCode::DuplicateId, kNone, unknown[i].words[0]);
    for (StdProperty p : {StdProperty::Values, StdProperty::Groups, StdProperty::Triangles})
      if (!has(p)) add(ProblemCode::MissingProperty, int32_t(p));
    return true;
  }

  // Locates the payload behind an info struct of `info_size` bytes aligned to `alignment`.
  bool split_info(StdProperty p, uint32_t info_size, uint32_t alignment, void* info) {
    PropertySpan& s = span(p);
    if (s.length < info_size) {
      add_at(ProblemCode::InfoSize, p, s.length, info_size);
      s.table_index = kNone;
      return false;
    }
    std::memcpy(info, d_ + s.offset, info_size);
    const uint64_t pad = pad_to(info_size, alignment);
    if (info_size + pad > s.length) {
      add_at(ProblemCode::InfoSize, p, s.length, info_size + pad);
      s.table_index = kNone;
      return false;
    }
    check_zero_bytes(s.offset + info_size, s.offset + info_size + pad, int32_t(p), s.table_index);
    s.payload_offset = s.offset + info_size + pad;
    s.payload_length = s.length - info_size - pad;
    s.payload_alignment = alignment;
    return true;
  }

  uint64_t array_count(StdProperty p) {
    if (!has(p)) return 0;
    const uint32_t es = std_property_element_size(p);
    const PropertySpan& s = span(p);
    if (s.length % es != 0) add_at(ProblemCode::ArraySize, p, s.length, align_up(s.length, es));
    return s.length / es;
  }

  template <class T>
  T element(StdProperty p, uint64_t i) {
    T t;
    std::memcpy(&t, d_ + span(p).payload_offset + i * sizeof(T), sizeof(T));
    return t;
  }

  // ---- properties -------------------------------------------------------------------------
  uint32_t fmt_ = 0;  // value format, 0 if unknown or no Values
  bool values_ok_ = false;

  void values() {
    if (!has(StdProperty::Values)) return;
    ValuesInfo vi;
    PropertySpan& s = span(StdProperty::Values);
    if (s.length < sizeof(ValuesInfo)) {
      add_at(ProblemCode::InfoSize, StdProperty::Values, s.length, sizeof(ValuesInfo));
      s.table_index = kNone;
      return;
    }
    std::memcpy(&vi, d_ + s.offset, sizeof(vi));
    L_.values_info = vi;
    fmt_ = vi.value_format;
    const uint32_t a = vi.value_byte_alignment;
    if (vi.value_format == kDispC1 ? a != 128 : (a < 4 || !is_pow2(a)))
      add_at(ProblemCode::ValueAlignment, StdProperty::Values, a, vi.value_format == kDispC1 ? 128 : 4);
    if (!split_info(StdProperty::Values, sizeof(ValuesInfo), a ? a : 1, &vi)) return;
    if (vi.value_count == 0 || vi.value_byte_size == 0)
      add_at(ProblemCode::ValuesEmpty, StdProperty::Values, vi.value_count, vi.value_byte_size);
    const uint64_t need = uint64_t(vi.value_count) * vi.value_byte_size;
    if (need != s.payload_length) add_at(ProblemCode::ValuesSize, StdProperty::Values, s.payload_length, need);
    const uint32_t fs = format_byte_size(vi.value_format);
    if (fs == 0) {
      add_at(ProblemCode::ValueFormatUnknown, StdProperty::Values, vi.value_format);
    } else if (vi.value_byte_size != fs && vi.value_byte_size != 0 &&
               !(vi.value_format == kR11Packed && vi.value_byte_size == 4)) {
      add_at(ProblemCode::ValueByteSize, StdProperty::Values, vi.value_byte_size, fs);
    }
    if (vi.value_layout != uint32_t(ValueLayout::UMajor) && vi.value_layout != uint32_t(ValueLayout::BirdCurve))
      add_at(ProblemCode::ValueLayoutEnum, StdProperty::Values, vi.value_layout);
    if (vi.value_frequency != uint32_t(ValueFrequency::PerVertex) &&
        vi.value_frequency != uint32_t(ValueFrequency::PerTriangle))
      add_at(ProblemCode::ValueFrequencyEnum, StdProperty::Values, vi.value_frequency);
    const uint32_t bird = uint32_t(ValueLayout::BirdCurve);
    if ((vi.value_format == kDispC1 &&
         (vi.value_layout != bird || vi.value_frequency != uint32_t(ValueFrequency::PerVertex))) ||
        (vi.value_format == kOpaC1 &&
         (vi.value_layout != bird || vi.value_frequency != uint32_t(ValueFrequency::PerTriangle))))
      add_at(ProblemCode::BlockLayout, StdProperty::Values, vi.value_layout, vi.value_frequency);
    if (vi.value_frequency == uint32_t(ValueFrequency::PerVertex) && !is_displacement_format(vi.value_format))
      add_at(ProblemCode::DisplacementFormat, StdProperty::Values, vi.value_format);
    values_ok_ = need == s.payload_length;
    if (values_ok_ && vi.value_format == kR11Pack16 && vi.value_byte_size == 2) {
      for (uint64_t i = 0; i < vi.value_count; ++i) {
        uint16_t x;
        std::memcpy(&x, d_ + s.payload_offset + 2 * i, 2);
        if (x > 2047) {
          add_at(ProblemCode::R11Range, StdProperty::Values, x, 2047);
          break;
        }
      }
    }
  }

  bool info16(StdProperty p, ElementInfo* e) {
    if (!has(p)) return false;
    PropertySpan& s = span(p);
    if (s.length < sizeof(ElementInfo)) {
      add_at(ProblemCode::InfoSize, p, s.length, sizeof(ElementInfo));
      s.table_index = kNone;
      return false;
    }
    std::memcpy(e, d_ + s.offset, sizeof(*e));
    L_.element_info[uint32_t(p)] = *e;
    if (!mesh_format_allowed(p, *e))
      add_at(ProblemCode::MeshPropertyFormat, p, e->element_format, e->element_byte_size);
    const uint32_t a = is_pow2(e->element_byte_alignment) ? e->element_byte_alignment : 1;
    if (!split_info(p, sizeof(ElementInfo), a, e)) return false;
    const uint64_t need = uint64_t(e->element_count) * e->element_byte_size;
    if (need != s.payload_length || (e->element_byte_size == 0 && e->element_count != 0)) {
      add_at(ProblemCode::PropertySize, p, s.payload_length, need);
      return false;
    }
    return true;
  }

  // Reads element i of an Info16 payload as a signed 64-bit integer or a double.
  double element_number(StdProperty p, const ElementInfo& e, uint64_t i) {
    const uint8_t* at = d_ + span(p).payload_offset + i * e.element_byte_size;
    switch (Format(e.element_format)) {
      case Format::R8_uint:
      case Format::R8_unorm: return *at;
      case Format::R16_uint:
      case Format::R16_unorm:
      case Format::R11_unorm_pack16: {
        uint16_t x;
        std::memcpy(&x, at, 2);
        return x;
      }
      case Format::R16_sint: {
        int16_t x;
        std::memcpy(&x, at, 2);
        return x;
      }
      case Format::R32_uint: {
        uint32_t x;
        std::memcpy(&x, at, 4);
        return x;
      }
      case Format::R32_sint: {
        int32_t x;
        std::memcpy(&x, at, 4);
        return x;
      }
      case Format::R32_sfloat: {
        float x;
        std::memcpy(&x, at, 4);
        return x;
      }
      default: return 0;
    }
  }

  void content() {
    values();
    const uint64_t groups = array_count(StdProperty::Groups);
    const uint64_t tris = array_count(StdProperty::Triangles);
    L_.group_count = groups;
    L_.triangle_count = tris;
    if (has(StdProperty::Triangles) && tris == 0) add_at(ProblemCode::NoTriangles, StdProperty::Triangles);
    const uint64_t hist = array_count(StdProperty::HistogramEntries);
    const uint64_t ghist = array_count(StdProperty::GroupHistograms);
    const uint64_t mhist = array_count(StdProperty::MeshHistogramEntries);
    const uint64_t mghist = array_count(StdProperty::MeshGroupHistograms);
    array_count(StdProperty::MeshGroups);
    const uint64_t tmips = array_count(StdProperty::TriangleUncompressedMips);
    const uint64_t gmips = array_count(StdProperty::GroupUncompressedMips);

    const bool block = fmt_ == kDispC1 || fmt_ == kOpaC1;
    const bool hist_ok = has(StdProperty::HistogramEntries) && has(StdProperty::GroupHistograms);
    if (block && !hist_ok) add(ProblemCode::MissingHistograms, int32_t(StdProperty::Values), fmt_);
    if (has(StdProperty::GroupHistograms) && ghist != groups)
      add_at(ProblemCode::HistogramGroups, StdProperty::GroupHistograms, ghist, groups);
    histogram_ranges(StdProperty::GroupHistograms, ghist, hist);
    histogram_ranges(StdProperty::MeshGroupHistograms, mghist, mhist);

    groups_and_triangles(groups, tris, hist_ok && ghist == groups, ghist, hist);
    mips(tmips, tris, gmips, groups);
    min_maxs(tris);
    mesh_properties(groups, tris);
    if (errors_ == 0) decoded_values(groups, tris);
  }

  // On a file NVIDIA accepts: decodes every displacement triangle (R11 values: DispC1, pack16,
  // packed_align32) to check its TriangleMinMaxs entry against the decoded values, and every
  // DispC1 block below its format's level for set bits its decoder does not read. Reports the
  // first offending triangle of each kind.
  void decoded_values(uint64_t groups, uint64_t tris) {
    const ValuesInfo& vi = L_.values_info;
    const bool r11 = fmt_ == kDispC1 || (fmt_ == kR11Pack16 && vi.value_byte_size == 2) || fmt_ == kR11Packed;
    if (!r11 || vi.value_frequency != uint32_t(ValueFrequency::PerVertex)) return;
    const auto mp = StdProperty::TriangleMinMaxs;
    const ElementInfo& me = L_.element_info[uint32_t(mp)];
    const bool check_min_max = has(mp) && me.element_format == kR11Pack16 && me.element_byte_size == 2 &&
                               uint64_t(me.element_count) == 2 * tris && span(mp).payload_length >= 4 * tris;
    const uint8_t* values = d_ + span(StdProperty::Values).payload_offset;
    bool want_min_max = check_min_max, want_bits = fmt_ == kDispC1;
    uint16_t dec[561];
    for (uint64_t g = 0; g < groups && (want_min_max || want_bits); ++g) {
      const Group gr = element<Group>(StdProperty::Groups, g);
      const uint64_t tl = std::min<uint64_t>(uint64_t(gr.triangle_first) + gr.triangle_count, tris);
      for (uint64_t t = gr.triangle_first; t < tl && (want_min_max || want_bits); ++t) {
        const Triangle tr = element<Triangle>(StdProperty::Triangles, t);
        const uint32_t level = tr.subdiv_level;
        if (level > 5) continue;  // above DispC1's range: reported, nothing to decode
        const uint32_t n = vertex_count(level);
        if (fmt_ == kDispC1) {
          const auto f = dispc1::BlockFormat(tr.block_format);
          const uint8_t* at = values + gr.value_first + tr.values_offset;
          if (want_min_max) dispc1::decode_triangle(f, level, at, dispc1::Layout::BirdCurve, dec);
          if (want_bits && level < dispc1::block_level(f)) {
            const uint32_t bit = dispc1::first_unread_bit(f, level, at);
            if (bit != UINT32_MAX) {
              add(ProblemCode::SubLevelBits, int32_t(StdProperty::Values), bit, uint64_t(f) << 8 | level, int64_t(g),
                  int64_t(t), span(StdProperty::Values).table_index);
              want_bits = false;
            }
          }
        } else if (!want_min_max) {
          continue;
        } else if (fmt_ == kR11Pack16) {
          std::memcpy(dec, values + 2 * (uint64_t(gr.value_first) + tr.values_offset), 2 * size_t(n));
        } else {  // packed_align32: 11-bit values LSB-first from the triangle's byte offset
          const uint8_t* at = values + uint64_t(gr.value_first) * vi.value_byte_size + tr.values_offset;
          for (uint32_t i = 0; i < n; ++i) {
            uint32_t x = 0;
            for (uint32_t b = 0; b < 11; ++b) {
              const uint32_t bit = 11 * i + b;
              x |= uint32_t((at[bit >> 3] >> (bit & 7)) & 1u) << b;
            }
            dec[i] = uint16_t(x);
          }
        }
        if (!want_min_max) continue;
        uint16_t lo = 2047, hi = 0;
        for (uint32_t i = 0; i < n; ++i) lo = std::min(lo, dec[i]), hi = std::max(hi, dec[i]);
        uint16_t flo, fhi;
        std::memcpy(&flo, d_ + span(mp).payload_offset + 4 * t, 2);
        std::memcpy(&fhi, d_ + span(mp).payload_offset + 4 * t + 2, 2);
        if (flo != lo || fhi != hi) {
          add(ProblemCode::MinMaxDecoded, int32_t(mp), uint64_t(flo) << 16 | fhi, uint64_t(lo) << 16 | hi, int64_t(g),
              int64_t(t), span(mp).table_index);
          want_min_max = false;
        }
      }
    }
  }

  void histogram_ranges(StdProperty p, uint64_t ranges, uint64_t entries) {
    for (uint64_t g = 0; g < ranges; ++g) {
      const auto r = element<GroupHistogramRange>(p, g);
      if (uint64_t(r.entry_first) + r.entry_count > entries)
        add(ProblemCode::HistogramRange, int32_t(p), uint64_t(r.entry_first) + r.entry_count, entries, int64_t(g), -1,
            span(p).table_index);
    }
  }

  void groups_and_triangles(uint64_t groups, uint64_t tris, bool check_hist, uint64_t ghist, uint64_t hist) {
    const ValuesInfo& vi = L_.values_info;
    const uint64_t total_values = has(StdProperty::Values) ? vi.value_count : 0;
    const int32_t tp = int32_t(StdProperty::Triangles), ti = span(StdProperty::Triangles).table_index;
    uint64_t tri_end = 0, val_end = 0;
    for (uint64_t g = 0; g < groups; ++g) {
      const Group gr = element<Group>(StdProperty::Groups, g);
      const uint64_t tf = gr.triangle_first, tl = tf + gr.triangle_count;
      const uint64_t vf = gr.value_first, vl = vf + gr.value_count;
      const int32_t gp = int32_t(StdProperty::Groups), gi = span(StdProperty::Groups).table_index;
      if (tf < tri_end) add(ProblemCode::GroupRange, gp, tf, tri_end, int64_t(g), -1, gi);
      if (vf < val_end) add(ProblemCode::GroupRange, gp, vf, val_end, int64_t(g), -1, gi);
      if (tl > tris) add(ProblemCode::GroupRange, gp, tl, tris, int64_t(g), -1, gi);
      if (vl > total_values) add(ProblemCode::GroupRange, gp, vl, total_values, int64_t(g), -1, gi);
      if (gr.min_subdiv_level > gr.max_subdiv_level)
        add(ProblemCode::GroupLevels, gp, gr.min_subdiv_level, gr.max_subdiv_level, int64_t(g), -1, gi);
      if (gr.max_subdiv_level > kMaxBaryLevel)
        add(ProblemCode::SubdivLevel, gp, gr.max_subdiv_level, kMaxBaryLevel, int64_t(g), -1, gi);
      if (has(StdProperty::MeshDisplacementDirectionBounds) && (gr.float_bias[0] != 0.0f || gr.float_scale[0] != 1.0f))
        add(ProblemCode::GroupBiasScale, gp, 0, 0, int64_t(g), -1, gi);
      tri_end = std::max(tri_end, tl);
      val_end = std::max(val_end, vl);

      // Group values measured in the unit triangle offsets use: bytes for packed_align32.
      const uint64_t group_units = fmt_ == kR11Packed ? gr.value_count * uint64_t(vi.value_byte_size) : gr.value_count;
      uint64_t counts[kMaxBaryLevel + 1][4] = {};
      uint64_t prev_end = 0;
      const uint64_t last = std::min(tl, tris);
      for (uint64_t t = tf; t < last; ++t) {
        const Triangle tr = element<Triangle>(StdProperty::Triangles, t);
        const uint32_t level = tr.subdiv_level, bf = tr.block_format;
        const auto at = [&](ProblemCode c, uint64_t v, uint64_t e) { add(c, tp, v, e, int64_t(g), int64_t(t), ti); };
        if (level > kMaxBaryLevel) {
          at(ProblemCode::SubdivLevel, level, kMaxBaryLevel);
          continue;
        }
        if (level < gr.min_subdiv_level || level > gr.max_subdiv_level)
          at(ProblemCode::TriangleLevel, level, gr.max_subdiv_level);
        if (bf < 4) ++counts[level][bf];
        uint64_t range = 0;
        if (fmt_ == kDispC1) {
          if (bf < 1 || bf > 3) {
            at(ProblemCode::BlockFormat, bf, 3);
            continue;
          }
          const uint32_t f = bf + 2, bytes = bf == 1 ? 64 : 128;
          if (tr.values_offset % bytes) at(ProblemCode::TriangleOffsetAlignment, tr.values_offset, bytes);
          range = (uint64_t(1) << (2 * (level > f ? level - f : 0))) * bytes;
          if (level > 5) at(ProblemCode::FormatLevel, level, 5);
        } else if (fmt_ == kOpaC1) {
          if (bf < 1 || bf > 2) {
            at(ProblemCode::BlockFormat, bf, 2);
            continue;
          }
          const uint64_t per_byte = bf == 1 ? 8 : 4;
          range = (uint64_t(triangle_count(level)) + per_byte - 1) / per_byte;
          if (level > 12) at(ProblemCode::FormatLevel, level, 12);
        } else {
          const uint64_t n =
              vi.value_frequency == uint32_t(ValueFrequency::PerTriangle) ? triangle_count(level) : vertex_count(level);
          if (bf != 0) at(ProblemCode::UncompressedBlockFormat, bf, 0);
          if (fmt_ == kR11Packed) {
            range = (n * 11 + 31) / 32 * 4;
            if (tr.values_offset % 4) at(ProblemCode::PackedRange, tr.values_offset, 4);
          } else {
            range = n;
          }
        }
        const uint64_t end = uint64_t(tr.values_offset) + range;
        if (end > group_units) at(ProblemCode::TriangleRange, end, group_units);
        if (tr.values_offset < prev_end) at(ProblemCode::TriangleOverlap, tr.values_offset, prev_end);
        prev_end = std::max(prev_end, end);
      }
      if (check_hist && g < ghist) histogram_counts(g, counts, hist);
    }
  }

  void histogram_counts(uint64_t g, const uint64_t (&counts)[kMaxBaryLevel + 1][4], uint64_t hist) {
    const auto r = element<GroupHistogramRange>(StdProperty::GroupHistograms, g);
    if (uint64_t(r.entry_first) + r.entry_count > hist) return;  // reported as HistogramRange
    uint64_t listed[kMaxBaryLevel + 1][4] = {};
    const int32_t p = int32_t(StdProperty::HistogramEntries);
    const int32_t ti = span(StdProperty::HistogramEntries).table_index;
    for (uint64_t e = r.entry_first; e < uint64_t(r.entry_first) + r.entry_count; ++e) {
      const auto h = element<HistogramEntry>(StdProperty::HistogramEntries, e);
      if (h.subdiv_level > kMaxBaryLevel || h.block_format > 3) {
        add(ProblemCode::HistogramCount, p, h.count, 0, int64_t(g), -1, ti);
        continue;
      }
      listed[h.subdiv_level][h.block_format] += h.count;
    }
    for (uint32_t l = 0; l <= kMaxBaryLevel; ++l)
      for (uint32_t f = 0; f < 4; ++f)
        if (listed[l][f] != counts[l][f])
          add(ProblemCode::HistogramCount, p, listed[l][f], counts[l][f], int64_t(g), -1, ti);
  }

  void mips(uint64_t tmips, uint64_t tris, uint64_t gmips, uint64_t groups) {
    const int n = int(has(StdProperty::TriangleUncompressedMips)) + int(has(StdProperty::UncompressedMips)) +
                  int(has(StdProperty::GroupUncompressedMips));
    if (n == 0) return;
    if (n != 3) add(ProblemCode::MipsIncomplete, kNone, uint64_t(n), 3);
    if (fmt_ != kDispC1) add(ProblemCode::MipsFormat, kNone, fmt_, kDispC1);
    if (has(StdProperty::TriangleUncompressedMips) && tmips != tris)
      add_at(ProblemCode::MipsCount, StdProperty::TriangleUncompressedMips, tmips, tris);
    if (has(StdProperty::GroupUncompressedMips) && gmips != groups)
      add_at(ProblemCode::MipsCount, StdProperty::GroupUncompressedMips, gmips, groups);
    ElementInfo e;
    if (!info16(StdProperty::UncompressedMips, &e)) return;
    if (e.element_format != kR11Packed || e.element_byte_size != 1)
      add_at(ProblemCode::MipsElementFormat, StdProperty::UncompressedMips, e.element_format, e.element_byte_size);
    if (n != 3 || tmips != tris || gmips != groups || e.element_format != kR11Packed || e.element_byte_size != 1)
      return;
    // Offsets in bytes (element size 1): each group's mips inside the data, each triangle's
    // (or ~0 for none) 4-byte aligned, ascending, inside its group's, below its level.
    const int32_t gp = int32_t(StdProperty::GroupUncompressedMips),
                  gi = span(StdProperty::GroupUncompressedMips).table_index;
    const int32_t tp = int32_t(StdProperty::TriangleUncompressedMips),
                  ti = span(StdProperty::TriangleUncompressedMips).table_index;
    uint64_t group_end = 0;
    for (uint64_t g = 0; g < groups; ++g) {
      const auto gm = element<GroupUncompressedMip>(StdProperty::GroupUncompressedMips, g);
      const uint64_t first = gm.mip_first, end = first + gm.mip_count;
      if (end > e.element_count || first < group_end)
        add(ProblemCode::MipsRange, gp, end, e.element_count, int64_t(g), -1, gi);
      group_end = std::max(group_end, end);
      const Group gr = element<Group>(StdProperty::Groups, g);
      const uint64_t tf = gr.triangle_first, tl = std::min<uint64_t>(tf + gr.triangle_count, tris);
      uint64_t prev_end = 0;
      for (uint64_t t = tf; t < tl; ++t) {
        const auto m = element<TriangleUncompressedMip>(StdProperty::TriangleUncompressedMips, t);
        if (m.mip_offset == UINT32_MAX) continue;
        const Triangle tr = element<Triangle>(StdProperty::Triangles, t);
        if (m.subdiv_level >= tr.subdiv_level)
          add(ProblemCode::MipsLevel, tp, m.subdiv_level, tr.subdiv_level, int64_t(g), int64_t(t), ti);
        const uint64_t bytes =
            m.subdiv_level > kMaxBaryLevel ? UINT32_MAX : (vertex_count(m.subdiv_level) * 11 + 31) / 32 * 4;
        const uint64_t mip_end = uint64_t(m.mip_offset) + bytes;
        if (m.mip_offset % 4 || m.mip_offset < prev_end || mip_end > gm.mip_count)
          add(ProblemCode::MipsRange, tp, m.mip_offset, gm.mip_count, int64_t(g), int64_t(t), ti);
        prev_end = std::max(prev_end, mip_end);
      }
    }
  }

  void min_maxs(uint64_t tris) {
    ElementInfo e;
    if (!has(StdProperty::TriangleMinMaxs)) return;
    const bool ok = info16(StdProperty::TriangleMinMaxs, &e);
    if (!has(StdProperty::TriangleMinMaxs) && !ok) return;
    uint32_t want = fmt_;
    if (fmt_ == kDispC1 || fmt_ == kR11Packed) want = kR11Pack16;
    if (fmt_ == kOpaC1) want = uint32_t(Format::R8_uint);
    const auto p = StdProperty::TriangleMinMaxs;
    if (e.element_format != want || e.element_byte_size != format_byte_size(want))
      add_at(ProblemCode::MinMaxFormat, p, e.element_format, want);
    if (uint64_t(e.element_count) != 2 * tris) add_at(ProblemCode::MinMaxCount, p, e.element_count, 2 * tris);
    if (!ok || e.element_format != want || e.element_byte_size == 0 || e.element_byte_size != format_byte_size(want))
      return;
    const uint64_t pairs = e.element_count / 2;
    bool order_reported = false, range_reported = false;
    for (uint64_t t = 0; t < pairs; ++t) {
      const double lo = element_number(p, e, 2 * t), hi = element_number(p, e, 2 * t + 1);
      if (lo > hi && !order_reported) {
        add(ProblemCode::MinMaxOrder, int32_t(p), uint64_t(lo), uint64_t(hi), -1, int64_t(t), span(p).table_index);
        order_reported = true;
      }
      if (want == kR11Pack16 && (lo > 2047 || hi > 2047) && !range_reported) {
        add(ProblemCode::R11Range, int32_t(p), uint64_t(std::max(lo, hi)), 2047, -1, int64_t(t), span(p).table_index);
        range_reported = true;
      }
    }
  }

  void mesh_properties(uint64_t /*groups*/, uint64_t tris) {
    ElementInfo e;
    for (StdProperty p : {StdProperty::MeshDisplacementDirections, StdProperty::MeshDisplacementDirectionBounds,
                          StdProperty::MeshTriangleFlags, StdProperty::MeshPositions, StdProperty::MeshTriangleIndices})
      info16(p, &e);
    const auto p = StdProperty::MeshTriangleMappings;
    if (!info16(p, &e) || !mesh_format_allowed(p, e)) return;
    const bool is_signed =
        e.element_format == uint32_t(Format::R32_sint) || e.element_format == uint32_t(Format::R16_sint);
    for (uint64_t i = 0; i < e.element_count; ++i) {
      const double m = element_number(p, e, i);
      if (m >= double(tris) || m < (is_signed ? -4.0 : 0.0)) {
        add(ProblemCode::MappingRange, int32_t(p), uint64_t(int64_t(m)), tris, -1, int64_t(i), span(p).table_index);
        return;
      }
    }
  }
};

}  // namespace

size_t validate(const uint8_t* data, size_t size, const ValidateOptions* /*options*/, FileLayout* layout,
                Problem* problems, size_t capacity) {
  FileLayout local;
  if (!problems) capacity = 0;
  Validator v(data, data ? size : 0, layout ? layout : &local, problems, capacity);
  return v.run();
}

bool read_property_info(const uint8_t* data, size_t size, uint64_t index, PropertyInfo* out) {
  Header h;
  if (!read_at(data, size, 0, &h)) return false;
  if (index >= h.property_info_length / sizeof(PropertyInfo)) return false;
  if (index > (UINT64_MAX - h.property_info_offset) / sizeof(PropertyInfo) - 1) return false;
  return read_at(data, size, h.property_info_offset + index * sizeof(PropertyInfo), out);
}

}  // namespace microbake::bary
