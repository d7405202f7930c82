// microbake._native: a thin nanobind layer over the C++ core. numpy arrays in, numpy arrays
// and plain tuples out; argument checks at the boundary raise ValueError; no other logic.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <new>
#include <string>
#include <tuple>
#include <vector>

#include "microbake/bary.h"
#include "microbake/bird_curve.h"
#include "microbake/dispc1.h"
#include "microbake/omm.h"
#include "microbake/pages.h"

namespace nb = nanobind;
using namespace nb::literals;
namespace mb = microbake;
namespace bary = microbake::bary;
namespace dispc1 = microbake::dispc1;

namespace {

using Bytes = nb::ndarray<const uint8_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using U32 = nb::ndarray<const uint32_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using U64 = nb::ndarray<const uint64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using U16 = nb::ndarray<const uint16_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using F32 = nb::ndarray<const float, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using F64 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Image2D = nb::ndarray<nb::ndim<2>, nb::c_contig, nb::device::cpu>;  // float32 or uint8
using Uuid4 = std::tuple<uint32_t, uint32_t, uint32_t, uint32_t>;

// A call stopped through its cancel flag (Python: _native.Canceled).
struct CanceledError : std::exception {
  const char* what() const noexcept override { return "canceled"; }
};

void check_level(uint32_t level, uint32_t max_level = mb::kMaxBaryLevel) {
  if (level > max_level)
    throw nb::value_error(
        ("subdivision level " + std::to_string(level) + " is above " + std::to_string(max_level)).c_str());
}

void check_vertex(uint32_t u, uint32_t v, uint32_t level) {
  check_level(level);
  if (uint64_t(u) + v > (uint64_t(1) << level))
    throw nb::value_error("micro-vertex (u, v) is outside the triangle: u + v > 2^level");
}

void check_cell(uint32_t u, uint32_t v, uint32_t upper, uint32_t level) {
  check_level(level);
  const uint64_t n = uint64_t(1) << level;
  if (upper > 1 || uint64_t(u) + v + 1 + upper > n)
    throw nb::value_error("grid cell is outside the triangle: u + v must be <= 2^level - 1 (lower) or - 2 (upper)");
}

void check_index(uint64_t index, uint64_t count, const char* what) {
  if (index >= count) throw nb::index_error((std::string(what) + " index out of range").c_str());
}

template <class T>
nb::ndarray<nb::numpy, T> owned_array(std::vector<T>&& v, std::initializer_list<size_t> shape) {
  auto* heap = new std::vector<T>(std::move(v));
  nb::capsule owner(heap, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
  return nb::ndarray<nb::numpy, T>(heap->data(), shape, owner);
}

// An output array the core fills, from microbake::allocate_pages: large ones come on
// populated huge pages, so the threads that fill them take no page faults in turn.
template <class T>
struct RawArray {
  struct Block {
    void* base;
    size_t bytes;
  };
  T* data;
  size_t size;
  Block* block;
  explicit RawArray(size_t n) : data(nullptr), size(n), block(new Block{nullptr, std::max<size_t>(1, n * sizeof(T))}) {
    block->base = mb::allocate_pages(block->bytes);
    if (!block->base) {
      delete block;
      throw std::bad_alloc();
    }
    data = static_cast<T*>(block->base);
  }
  RawArray(const RawArray&) = delete;
  ~RawArray() {
    if (block) destroy(block);
  }
  static void destroy(Block* b) noexcept {
    mb::release_pages(b->base, b->bytes);
    delete b;
  }
  nb::ndarray<nb::numpy, T> release(std::initializer_list<size_t> shape) {
    Block* b = block;
    block = nullptr;
    nb::capsule owner(b, [](void* q) noexcept { destroy(static_cast<Block*>(q)); });
    return nb::ndarray<nb::numpy, T>(data, shape, owner);
  }
};

nb::tuple triangle_tuple(const mb::MicroTriangle& t) {
  return nb::make_tuple(t.w.u, t.w.v, t.u.u, t.u.v, t.v.u, t.v.v, t.flipped);
}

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
    case bary::WriteStatus::DuplicateStandard: throw nb::value_error("a standard .bary property is given twice");
    case bary::WriteStatus::BadAlignment: throw nb::value_error("payload alignment must be a power of two");
    default: throw nb::value_error("the .bary file would be too large");
  }
  std::string out(size, '\0');
  uint64_t written = 0;
  st = bary::serialize(in.data(), in.size(), reinterpret_cast<uint8_t*>(out.data()), out.size(), &written);
  if (st != bary::WriteStatus::Ok || written != size) throw nb::value_error("serialization failed");
  return nb::bytes(out.data(), out.size());
}

dispc1::BlockFormat check_format(uint32_t f) {
  if (!dispc1::is_valid(dispc1::BlockFormat(f)))
    throw nb::value_error(("DispC1 block format " + std::to_string(f) + " is not 1, 2 or 3").c_str());
  return dispc1::BlockFormat(f);
}

dispc1::Layout check_layout(uint32_t layout) {
  if (layout != 1 && layout != 2) throw nb::value_error("layout must be 1 (u-major) or 2 (bird curve)");
  return dispc1::Layout(layout);
}

void check_values(const U16& values, size_t count) {
  if (values.shape(0) != count)
    throw nb::value_error(
        ("expected " + std::to_string(count) + " values, got " + std::to_string(values.shape(0))).c_str());
  for (size_t i = 0; i < count; ++i)
    if (values.data()[i] > 2047) throw nb::value_error("UNORM11 values must be at most 2047");
}

}  // namespace

namespace {
namespace omm = microbake::omm;

// (cutoff, compare, opaque_above, filter, address_u, address_v, border_alpha, format,
//  promotion, special_indices, dedup, threads)
using OmmOptions =
    std::tuple<float, uint32_t, bool, uint32_t, uint32_t, uint32_t, float, uint32_t, uint32_t, bool, bool, uint32_t>;

omm::BakeOptions omm_options(const OmmOptions& o) {
  omm::BakeOptions opt;
  opt.cutoff = std::get<0>(o);
  if (std::get<1>(o) > 1) throw nb::value_error("compare is 0 (>) or 1 (>=)");
  opt.compare = omm::Compare(std::get<1>(o));
  opt.opaque_above = std::get<2>(o);
  if (std::get<3>(o) > 1) throw nb::value_error("filter is 0 (nearest) or 1 (linear)");
  opt.filter = omm::Filter(std::get<3>(o));
  if (std::get<4>(o) > 4 || std::get<5>(o) > 4) throw nb::value_error("address modes are 0..4");
  opt.address_u = omm::Address(std::get<4>(o));
  opt.address_v = omm::Address(std::get<5>(o));
  opt.border_alpha = std::get<6>(o);
  if (std::get<7>(o) != 1 && std::get<7>(o) != 2) throw nb::value_error("format is 1 (2-state) or 2 (4-state)");
  opt.format = omm::Format(std::get<7>(o));
  if (std::get<8>(o) > 2) throw nb::value_error("promotion is 0 (nearest), 1 (force opaque) or 2 (force transparent)");
  opt.promotion = omm::Promotion(std::get<8>(o));
  opt.special_indices = std::get<9>(o);
  opt.dedup = std::get<10>(o);
  opt.threads = std::max<uint32_t>(1, std::get<11>(o));
  return opt;
}

std::vector<omm::Image> omm_images(const std::vector<Image2D>& images) {
  if (images.empty()) throw nb::value_error("at least one alpha image is needed");
  std::vector<omm::Image> out;
  for (const Image2D& im : images) {
    if (im.shape(0) == 0 || im.shape(1) == 0 || im.shape(0) > (1u << 16) || im.shape(1) > (1u << 16))
      throw nb::value_error("alpha images are 1..65536 texels on each side");
    omm::Image img{uint32_t(im.shape(1)), uint32_t(im.shape(0)), nullptr, nullptr};
    if (im.dtype() == nb::dtype<float>())
      img.alpha = static_cast<const float*>(im.data());
    else if (im.dtype() == nb::dtype<uint8_t>())
      img.alpha_u8 = static_cast<const uint8_t*>(im.data());
    else
      throw nb::value_error("alpha images are float32 or uint8");
    out.push_back(img);
  }
  return out;
}

}  // namespace

void bind_preview(nb::module_& m);  // binding/preview.cpp

NB_MODULE(_native, m) {
  bind_preview(m);
  m.doc() = "Microbake's C++ core (bird curve, .bary). Use microbake.bary / microbake.layout instead.";
  nb::exception<CanceledError>(m, "Canceled");
  m.attr("MAX_BARY_LEVEL") = mb::kMaxBaryLevel;

  // ---- bird curve ----
  m.def(
      "vertex_count",
      [](uint32_t level) {
        check_level(level);
        return mb::vertex_count(level);
      },
      "level"_a);
  m.def(
      "triangle_count",
      [](uint32_t level) {
        check_level(level);
        return mb::triangle_count(level);
      },
      "level"_a);
  m.def(
      "umajor_vertex_index",
      [](uint32_t u, uint32_t v, uint32_t level) {
        check_vertex(u, v, level);
        return mb::umajor_vertex_index(u, v, level);
      },
      "u"_a, "v"_a, "level"_a);
  m.def(
      "umajor_vertex",
      [](uint32_t index, uint32_t level) {
        check_level(level);
        check_index(index, mb::vertex_count(level), "vertex");
        const auto p = mb::umajor_vertex(index, level);
        return std::make_tuple(p.u, p.v);
      },
      "index"_a, "level"_a);
  m.def(
      "bird_vertex_index",
      [](uint32_t u, uint32_t v, uint32_t level) {
        check_vertex(u, v, level);
        return mb::bird_vertex_index(u, v, level);
      },
      "u"_a, "v"_a, "level"_a);
  m.def(
      "bird_vertex",
      [](uint32_t index, uint32_t level) {
        check_level(level);
        check_index(index, mb::vertex_count(level), "vertex");
        const auto p = mb::bird_vertex(index, level);
        return std::make_tuple(p.u, p.v);
      },
      "index"_a, "level"_a);
  m.def(
      "umajor_triangle_index",
      [](uint32_t u, uint32_t v, uint32_t upper, uint32_t level) {
        check_cell(u, v, upper, level);
        return mb::umajor_triangle_index({u, v, upper}, level);
      },
      "u"_a, "v"_a, "upper"_a, "level"_a);
  m.def(
      "umajor_triangle_cell",
      [](uint32_t index, uint32_t level) {
        check_level(level);
        check_index(index, mb::triangle_count(level), "triangle");
        const auto c = mb::umajor_triangle_cell(index, level);
        return std::make_tuple(c.u, c.v, c.upper);
      },
      "index"_a, "level"_a);
  m.def(
      "umajor_triangle",
      [](uint32_t index, uint32_t level) {
        check_level(level);
        check_index(index, mb::triangle_count(level), "triangle");
        return triangle_tuple(mb::umajor_triangle(index, level));
      },
      "index"_a, "level"_a);
  m.def(
      "bird_triangle_index",
      [](uint32_t u, uint32_t v, uint32_t upper, uint32_t level) {
        check_cell(u, v, upper, level);
        return mb::bird_triangle_index({u, v, upper}, level);
      },
      "u"_a, "v"_a, "upper"_a, "level"_a);
  m.def(
      "bird_triangle_cell",
      [](uint32_t index, uint32_t level) {
        check_level(level);
        check_index(index, mb::triangle_count(level), "triangle");
        const auto c = mb::bird_triangle_cell(index, level);
        return std::make_tuple(c.u, c.v, c.upper);
      },
      "index"_a, "level"_a);
  m.def(
      "bird_triangle",
      [](uint32_t index, uint32_t level) {
        check_level(level);
        check_index(index, mb::triangle_count(level), "triangle");
        return triangle_tuple(mb::bird_triangle(index, level));
      },
      "index"_a, "level"_a);
  m.def(
      "bird_triangle_at",
      [](float u, float v, uint32_t level) {
        check_level(level);
        return mb::bird_triangle_at(u, v, level);
      },
      "u"_a, "v"_a, "level"_a);
  m.def(
      "vertex_level",
      [](uint32_t u, uint32_t v, uint32_t level) {
        check_vertex(u, v, level);
        return mb::vertex_level(u, v, level);
      },
      "u"_a, "v"_a, "level"_a);
  m.def(
      "vertex_type",
      [](uint32_t u, uint32_t v, uint32_t level) {
        check_vertex(u, v, level);
        return uint32_t(mb::vertex_type(u, v, level));
      },
      "u"_a, "v"_a, "level"_a);
  m.def(
      "umajor_to_bird_vertices",
      [](uint32_t level) {
        check_level(level, 12);
        std::vector<uint32_t> out(mb::vertex_count(level));
        mb::fill_umajor_to_bird_vertices(level, out.data());
        const size_t n = out.size();
        return owned_array(std::move(out), {n});
      },
      "level"_a);
  m.def(
      "bird_vertices",
      [](uint32_t level) {
        check_level(level, 12);
        std::vector<uint32_t> out(2 * size_t(mb::vertex_count(level)));
        mb::fill_bird_vertices(level, out.data());
        const size_t n = out.size() / 2;
        return owned_array(std::move(out), {n, 2});
      },
      "level"_a);
  m.def(
      "bird_triangles",
      [](uint32_t level) {
        check_level(level, 12);
        std::vector<uint32_t> out(7 * size_t(mb::triangle_count(level)));
        mb::fill_bird_triangles(level, out.data());
        const size_t n = out.size() / 7;
        return owned_array(std::move(out), {n, 7});
      },
      "level"_a);
  m.def(
      "umajor_triangles",
      [](uint32_t level) {
        check_level(level, 12);
        std::vector<uint32_t> out(7 * size_t(mb::triangle_count(level)));
        mb::fill_umajor_triangles(level, out.data());
        const size_t n = out.size() / 7;
        return owned_array(std::move(out), {n, 7});
      },
      "level"_a);

  m.def(
      "block_splits",
      [](uint32_t base_level, uint32_t block_level) {
        check_level(base_level, 12);
        check_level(block_level);
        const uint32_t depth = base_level > block_level ? base_level - block_level : 0;
        const size_t count = mb::triangle_count(depth);
        std::vector<uint32_t> out(9 * count);
        for (uint32_t k = 0; k < count; ++k) {
          const auto b = mb::block_split(k, base_level, block_level);
          uint32_t* o = out.data() + 9 * size_t(k);
          o[0] = b.corners.w.u, o[1] = b.corners.w.v, o[2] = b.corners.u.u, o[3] = b.corners.u.v;
          o[4] = b.corners.v.u, o[5] = b.corners.v.v, o[6] = b.corners.flipped, o[7] = b.sign_bits;
          o[8] = b.base_edge_indices;
        }
        return owned_array(std::move(out), {count, 9});
      },
      "base_level"_a, "block_level"_a);

  // ---- DispC1 ----
  m.def(
      "dispc1_decode_block",
      [](uint32_t format, Bytes block, uint32_t level) {
        const auto f = check_format(format);
        check_level(level, dispc1::block_level(f));
        if (block.shape(0) != dispc1::block_bytes(f)) throw nb::value_error("block has the wrong size for its format");
        std::vector<uint16_t> out(mb::vertex_count(level));
        dispc1::decode_block(f, level, block.data(), out.data());
        const size_t n = out.size();
        return owned_array(std::move(out), {n});
      },
      "format"_a, "block"_a, "level"_a);
  m.def(
      "dispc1_encode_block",
      [](uint32_t format, uint32_t level, U16 ref, uint32_t strategy) {
        const auto f = check_format(format);
        check_level(level, dispc1::block_level(f));
        check_values(ref, mb::vertex_count(level));
        if (strategy > 1) throw nb::value_error("strategy must be 0 (reference) or 1 (optimized)");
        std::string block(dispc1::block_bytes(f), '\0');
        std::vector<uint16_t> dec(mb::vertex_count(level));
        const uint64_t sse = dispc1::encode_block(f, level, ref.data(), dispc1::Strategy(strategy),
                                                  reinterpret_cast<uint8_t*>(block.data()), dec.data());
        const size_t n = dec.size();
        return nb::make_tuple(nb::bytes(block.data(), block.size()), owned_array(std::move(dec), {n}), sse);
      },
      "format"_a, "level"_a, "ref"_a, "strategy"_a);
  m.def(
      "dispc1_decode_triangle",
      [](uint32_t format, uint32_t level, Bytes data, uint32_t layout) {
        const auto f = check_format(format);
        check_level(level, dispc1::kMaxLevel);
        if (data.shape(0) < dispc1::triangle_bytes(f, level))
          throw nb::value_error("not enough bytes for the triangle");
        std::vector<uint16_t> out(mb::vertex_count(level));
        dispc1::decode_triangle(f, level, data.data(), check_layout(layout), out.data());
        const size_t n = out.size();
        return owned_array(std::move(out), {n});
      },
      "format"_a, "level"_a, "data"_a, "layout"_a);
  m.def(
      "dispc1_encode_triangle",
      [](uint32_t format, uint32_t level, U16 ref, uint32_t layout, uint32_t strategy) {
        const auto f = check_format(format);
        check_level(level, dispc1::kMaxLevel);
        check_values(ref, mb::vertex_count(level));
        if (strategy > 1) throw nb::value_error("strategy must be 0 (reference) or 1 (optimized)");
        std::string data(dispc1::triangle_bytes(f, level), '\0');
        std::vector<uint16_t> dec(mb::vertex_count(level));
        const uint64_t sse =
            dispc1::encode_triangle(f, level, ref.data(), check_layout(layout), dispc1::Strategy(strategy),
                                    reinterpret_cast<uint8_t*>(data.data()), dec.data());
        const size_t n = dec.size();
        return nb::make_tuple(nb::bytes(data.data(), data.size()), owned_array(std::move(dec), {n}), sse);
      },
      "format"_a, "level"_a, "ref"_a, "layout"_a, "strategy"_a);

  m.def(
      "dispc1_compress_mesh",
      [](U32 indices, Bytes levels, U16 values, nb::object value_offsets, uint32_t layout, float min_psnr,
         int32_t max_error, uint32_t formats, uint32_t lossless_boundary, uint32_t threads, uint32_t strategy,
         nb::object cancel) {
        const size_t t = levels.shape(0);
        if (indices.shape(0) != 3 * t) throw nb::value_error("indices must hold 3 vertex ids per triangle");
        if (strategy > 1) throw nb::value_error("strategy must be 0 (reference) or 1 (optimized)");
        if (t > UINT32_MAX) throw nb::value_error("too many triangles");
        const uint64_t* offsets = nullptr;
        U64 off_arr;
        uint64_t needed = 0;
        for (size_t i = 0; i < t; ++i) {
          if (levels.data()[i] > dispc1::kMaxLevel) throw nb::value_error("DispC1 levels are 0..5");
          needed += mb::vertex_count(levels.data()[i]);
        }
        if (!value_offsets.is_none()) {
          off_arr = nb::cast<U64>(value_offsets);
          if (off_arr.shape(0) != t) throw nb::value_error("value_offsets needs one entry per triangle");
          offsets = off_arr.data();
          for (size_t i = 0; i < t; ++i)
            if (offsets[i] + mb::vertex_count(levels.data()[i]) > values.shape(0))
              throw nb::value_error("a triangle's values lie outside the values array");
        } else if (values.shape(0) < needed) {
          throw nb::value_error("values holds fewer values than the levels need");
        }
        dispc1::MeshInput in{uint32_t(t), indices.data(), levels.data(), values.data(), offsets, check_layout(layout)};
        if (lossless_boundary > 2)
          throw nb::value_error("lossless_boundary is 0 (off), 1 (all edge vertices) or 2 (even)");
        dispc1::CompressOptions opt{min_psnr,          max_error, formats,
                                    lossless_boundary, threads,   dispc1::Strategy(strategy)};
        U32 cancel_arr;
        if (!cancel.is_none()) {
          cancel_arr = nb::cast<U32>(cancel);
          if (cancel_arr.shape(0) < 1) throw nb::value_error("cancel is a uint32 array of one element");
          opt.cancel = cancel_arr.data();
        }
        const uint64_t bound = dispc1::compressed_bound(levels.data(), uint32_t(t), formats);
        // The compressor writes straight into a bytes object of the bound's size, shrunk to the
        // real size afterwards (a large block shrinks in place: no copy). Pages it never writes
        // are never touched.
        if (bound > uint64_t(PY_SSIZE_T_MAX)) throw nb::value_error("mesh too large");
        PyObject* data = PyBytes_FromStringAndSize(nullptr, Py_ssize_t(bound));
        if (!data) throw nb::python_error();
        nb::object data_owner = nb::steal(data);
        uint8_t* data_ptr = reinterpret_cast<uint8_t*>(PyBytes_AS_STRING(data));
        RawArray<uint32_t> byte_offsets(t);
        RawArray<uint16_t> block_formats(t), min_max(2 * t), decoded(values.shape(0));
        if (offsets || values.shape(0) != needed)  // values outside every triangle pass through
          std::memcpy(decoded.data, values.data(), values.shape(0) * sizeof(uint16_t));
        dispc1::MeshOutput out{data_ptr, bound, byte_offsets.data, block_formats.data, min_max.data, decoded.data};
        std::vector<uint32_t> conflicts(2 * 64);
        dispc1::MeshResult r;
        {
          nb::gil_scoped_release release;
          r = dispc1::compress_mesh(in, opt, out, conflicts.data(), 64);
        }
        if (r.status == dispc1::MeshStatus::LevelJump) {
          std::string msg = "neighbouring triangles differ by more than one subdivision level:";
          for (uint32_t i = 0; i < std::min<uint32_t>(r.conflict_count, 64); ++i)
            msg += " (" + std::to_string(conflicts[2 * i]) + ", " + std::to_string(conflicts[2 * i + 1]) + ")";
          if (r.conflict_count > 64) msg += " ... (" + std::to_string(r.conflict_count) + " pairs)";
          throw nb::value_error(msg.c_str());
        }
        if (r.status == dispc1::MeshStatus::BadValue) throw nb::value_error("UNORM11 values must be at most 2047");
        if (r.status == dispc1::MeshStatus::Canceled) throw CanceledError();
        if (r.status != dispc1::MeshStatus::Ok) throw nb::value_error("DispC1 mesh compression failed");
        nb::list hist;
        for (uint32_t l = 0; l <= dispc1::kMaxLevel; ++l)
          for (uint32_t f = 1; f <= 3; ++f)
            if (r.histogram[l][f]) hist.append(nb::make_tuple(r.histogram[l][f], l, f));
        const size_t nd = decoded.size;
        data = data_owner.release().ptr();
        if (_PyBytes_Resize(&data, Py_ssize_t(r.data_size)) != 0) throw nb::python_error();  // frees it on failure
        data_owner = nb::steal(data);
        return nb::make_tuple(data_owner, byte_offsets.release({t}), block_formats.release({t}),
                              min_max.release({t, 2}), decoded.release({nd}), hist, r.edge_mismatches, r.gate_failures);
      },
      "indices"_a, "levels"_a, "values"_a, "value_offsets"_a.none(), "layout"_a, "min_psnr"_a, "max_error"_a,
      "formats"_a, "lossless_boundary"_a, "threads"_a, "strategy"_a, "cancel"_a.none());
  m.def(
      "dispc1_decompress_mesh",
      [](Bytes levels, Bytes data, U32 byte_offsets, U16 block_formats, uint32_t layout, uint32_t threads) {
        const size_t t = levels.shape(0);
        if (byte_offsets.shape(0) != t || block_formats.shape(0) != t)
          throw nb::value_error("byte_offsets and block_formats need one entry per triangle");
        uint64_t total = 0;
        for (size_t i = 0; i < t; ++i) {
          const uint32_t lv = levels.data()[i];
          if (lv > dispc1::kMaxLevel) throw nb::value_error("DispC1 levels are 0..5");
          const auto f = check_format(block_formats.data()[i]);
          if (uint64_t(byte_offsets.data()[i]) + dispc1::triangle_bytes(f, lv) > data.shape(0))
            throw nb::value_error(("triangle " + std::to_string(i) + "'s blocks lie outside the data").c_str());
          total += mb::vertex_count(lv);
        }
        std::vector<uint16_t> values(total);
        {
          nb::gil_scoped_release release;
          dispc1::decompress_mesh(uint32_t(t), levels.data(), data.data(), byte_offsets.data(), block_formats.data(),
                                  check_layout(layout), nullptr, values.data(), threads);
        }
        return owned_array(std::move(values), {size_t(total)});
      },
      "levels"_a, "data"_a, "byte_offsets"_a, "block_formats"_a, "layout"_a, "threads"_a);

  // ---- .bary ----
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
  m.def(
      "grid_bird_triangles_at",
      [](F32 u, F32 v, uint32_t level) {
        check_level(level);
        if (u.shape(0) != v.shape(0)) throw nb::value_error("u and v need the same length");
        const size_t n = u.shape(0);
        RawArray<uint32_t> out(n);
        for (size_t i = 0; i < n; ++i) out.data[i] = mb::bird_triangle_at(u.data()[i], v.data()[i], level);
        return out.release({n});
      },
      "u"_a, "v"_a, "level"_a);
  m.def(
      "omm_bake",
      [](U32 indices, F32 uvs, Bytes levels, const std::vector<Image2D>& images, const OmmOptions& options,
         nb::object progress, nb::object cancel) {
        const size_t t = levels.shape(0);
        if (indices.shape(0) != 3 * t) throw nb::value_error("indices needs 3 entries per triangle");
        if (uvs.shape(0) % 2) throw nb::value_error("uvs holds (u, v) pairs");
        for (size_t i = 0; i < t; ++i)
          if (levels.data()[i] > omm::kMaxLevel)
            throw nb::value_error(("triangle " + std::to_string(i) + ": subdivision level " +
                                   std::to_string(levels.data()[i]) + " is above 12")
                                      .c_str());
        omm::BakeOptions opt = omm_options(options);
        U32 cancel_arr;
        if (!cancel.is_none()) {
          cancel_arr = nb::cast<U32>(cancel);
          if (cancel_arr.shape(0) < 1) throw nb::value_error("cancel is a uint32 array of one element");
          opt.cancel = cancel_arr.data();
        }
        const std::vector<omm::Image> imgs = omm_images(images);
        omm::BakeInput in{uint32_t(t),   indices.data(), uint32_t(uvs.shape(0) / 2), uvs.data(),
                          levels.data(), imgs.data(),    uint32_t(imgs.size())};
        const uint64_t bound = omm::array_bound(levels.data(), uint32_t(t), opt.format);
        std::unique_ptr<uint8_t[]> array(new uint8_t[std::max<uint64_t>(1, bound)]);
        std::unique_ptr<uint8_t[]> desc(new uint8_t[std::max<size_t>(1, 8 * t)]);
        RawArray<int32_t> index(t);
        uint64_t* counter = nullptr;
        if (!progress.is_none()) {
          auto p = nb::cast<nb::ndarray<uint64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>>(progress);
          if (p.shape(0) < 2) throw nb::value_error("progress is a uint64 array of two elements (done, total)");
          counter = p.data();
        }
        omm::BakeOutput out{array.get(), bound, desc.get(), index.data, counter};
        omm::BakeResult r;
        {
          nb::gil_scoped_release release;
          r = omm::bake(in, opt, out);
        }
        if (r.status == omm::BakeStatus::BadIndex) throw nb::value_error("a triangle index is outside the UV array");
        if (r.status == omm::BakeStatus::Canceled) throw CanceledError();
        if (r.status != omm::BakeStatus::Ok) throw nb::value_error("opacity micromap bake failed");
        return nb::make_tuple(nb::bytes(array.get(), r.array_size), nb::bytes(desc.get(), 8 * size_t(r.omm_count)),
                              index.release({t}), nb::make_tuple(r.states[0], r.states[1], r.states[2], r.states[3]),
                              r.nonfinite_triangles, r.bakes);
      },
      "indices"_a, "uvs"_a, "levels"_a, "images"_a, "options"_a, "progress"_a.none(), "cancel"_a.none());
  m.def(
      "omm_alpha_ranges",
      [](F64 uv, const std::vector<Image2D>& images, const OmmOptions& options) {
        if (uv.shape(0) % 6) throw nb::value_error("uv holds 6 coordinates per triangle");
        const size_t n = uv.shape(0) / 6;
        const omm::BakeOptions opt = omm_options(options);
        const std::vector<omm::Image> imgs = omm_images(images);
        RawArray<double> lo(n), hi(n);
        {
          nb::gil_scoped_release release;
          omm::alpha_ranges(uint32_t(n), uv.data(), imgs.data(), uint32_t(imgs.size()), opt, lo.data, hi.data);
        }
        return nb::make_tuple(lo.release({n}), hi.release({n}));
      },
      "uv"_a, "images"_a, "options"_a);
  m.def("bary_validate", &validate, "data"_a);
  m.def("bary_property_table", &property_table, "data"_a);
  m.def("bary_serialize", &serialize, "properties"_a);
}
