// microbake._native, DispC1 part: the block and triangle codec, the watertight mesh codec.
// Options and results are classes with named fields (DispC1CompressOptions takes its
// defaults from dispc1::CompressOptions' initialisers); failures raise microbake.errors
// exceptions whose `code` is the DispC1MeshStatus.
#include "microbake/dispc1.h"

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <algorithm>
#include <cstring>
#include <string>
#include <vector>

#include "bindings.h"
#include "common.h"
#include "microbake/bird_curve.h"

namespace microbake::binding {
namespace {

using namespace nb::literals;
namespace mb = microbake;
namespace dispc1 = microbake::dispc1;

dispc1::BlockFormat check_format(uint32_t f) {
  if (!dispc1::is_valid(dispc1::BlockFormat(f)))
    throw nb::value_error(("DispC1 block format " + std::to_string(f) + " is not 1, 2 or 3").c_str());
  return dispc1::BlockFormat(f);
}

void check_values(const U16& values, size_t count) {
  if (values.shape(0) != count)
    throw nb::value_error(
        ("expected " + std::to_string(count) + " values, got " + std::to_string(values.shape(0))).c_str());
  for (size_t i = 0; i < count; ++i)
    if (values.data()[i] > 2047) throw nb::value_error("UNORM11 values must be at most 2047");
}

// One encoded block or base triangle.
struct Encoded {
  nb::bytes data;
  nb::ndarray<nb::numpy, uint16_t> decoded;
  uint64_t sse;
};

// What compress_mesh gives back, by name.
struct CompressedMesh {
  nb::bytes data;
  nb::ndarray<nb::numpy, uint32_t> byte_offsets;
  nb::ndarray<nb::numpy, uint16_t> block_formats;
  nb::ndarray<nb::numpy, uint16_t> min_max;
  nb::ndarray<nb::numpy, uint16_t> decoded;
  nb::list histogram;  // [(count, level, block format)], by level then format
  uint32_t edge_mismatches;
  uint32_t gate_failures;
};

void bind_types(nb::module_& m) {
  nb::enum_<dispc1::Strategy>(m, "DispC1Strategy", nb::is_arithmetic(), "dispc1::Strategy: the block encoder")
      .value("Reference", dispc1::Strategy::Reference)
      .value("Optimized", dispc1::Strategy::Optimized);
  nb::enum_<dispc1::Layout>(m, "DispC1Layout", nb::is_arithmetic(), "dispc1::Layout: the order of a triangle's values")
      .value("UMajor", dispc1::Layout::UMajor)
      .value("BirdCurve", dispc1::Layout::BirdCurve);
  nb::enum_<dispc1::MeshStatus>(m, "DispC1MeshStatus", nb::is_arithmetic(),
                                "dispc1::MeshStatus: why a mesh compression failed (the `code` of its error)")
      .value("Ok", dispc1::MeshStatus::Ok)
      .value("LevelJump", dispc1::MeshStatus::LevelJump)
      .value("BadLevel", dispc1::MeshStatus::BadLevel)
      .value("BufferTooSmall", dispc1::MeshStatus::BufferTooSmall)
      .value("NoFormat", dispc1::MeshStatus::NoFormat)
      .value("BadValue", dispc1::MeshStatus::BadValue)
      .value("Canceled", dispc1::MeshStatus::Canceled);

  nb::class_<dispc1::CompressOptions>(m, "DispC1CompressOptions",
                                      "dispc1::CompressOptions; a new one holds the C++ defaults")
      .def(nb::init<>())
      .def_rw("min_psnr", &dispc1::CompressOptions::min_psnr, "Per-block PSNR gate in dB; <= 0: off")
      .def_rw("max_error", &dispc1::CompressOptions::max_error,
              ">= 0: every value within this |error| (replaces the PSNR gate); < 0: off")
      .def_rw("formats", &dispc1::CompressOptions::formats, "Bit f set: block format f allowed (0: all three)")
      .def_rw("lossless_boundary", &dispc1::CompressOptions::lossless_boundary,
              "0 off, 1 mesh-boundary edges exact (every vertex), 2 only their even vertices")
      .def_rw("threads", &dispc1::CompressOptions::threads, "0 or 1: one thread; the output never depends on it")
      .def_rw("strategy", &dispc1::CompressOptions::strategy, "The block encoder");

  nb::class_<Encoded>(m, "DispC1Encoded", "One encoded block or base triangle")
      .def_ro("data", &Encoded::data, "The block bytes")
      .def_ro("decoded", &Encoded::decoded, nb::rv_policy::reference, "The values as they decode")
      .def_ro("sse", &Encoded::sse, "Sum of squared errors");

  nb::class_<CompressedMesh>(m, "DispC1CompressedMesh", "What dispc1_compress_mesh gives back")
      .def_ro("data", &CompressedMesh::data, "Triangles in order, 128-byte formats at multiples of 128")
      .def_ro("byte_offsets", &CompressedMesh::byte_offsets, nb::rv_policy::reference, "Per triangle, into data")
      .def_ro("block_formats", &CompressedMesh::block_formats, nb::rv_policy::reference, "Per triangle")
      .def_ro("min_max", &CompressedMesh::min_max, nb::rv_policy::reference,
              "(triangles, 2): min and max of the decoded values")
      .def_ro("decoded", &CompressedMesh::decoded, nb::rv_policy::reference,
              "The decoded values, same layout and offsets as the input")
      .def_ro("histogram", &CompressedMesh::histogram, "[(count, level, block format)], by level then format")
      .def_ro("edge_mismatches", &CompressedMesh::edge_mismatches,
              "Constrained vertices that could not be reproduced (0: watertight)")
      .def_ro("gate_failures", &CompressedMesh::gate_failures,
              "Triangles that met no quality gate and took the last format");
}

void bind_codec(nb::module_& m) {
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
      [](uint32_t format, uint32_t level, U16 ref, dispc1::Strategy strategy) {
        const auto f = check_format(format);
        check_level(level, dispc1::block_level(f));
        check_values(ref, mb::vertex_count(level));
        std::string block(dispc1::block_bytes(f), '\0');
        std::vector<uint16_t> dec(mb::vertex_count(level));
        const uint64_t sse =
            dispc1::encode_block(f, level, ref.data(), strategy, reinterpret_cast<uint8_t*>(block.data()), dec.data());
        const size_t n = dec.size();
        return Encoded{nb::bytes(block.data(), block.size()), owned_array(std::move(dec), {n}), sse};
      },
      "format"_a, "level"_a, "ref"_a, "strategy"_a);
  m.def(
      "dispc1_decode_triangle",
      [](uint32_t format, uint32_t level, Bytes data, dispc1::Layout layout) {
        const auto f = check_format(format);
        check_level(level, dispc1::kMaxLevel);
        if (data.shape(0) < dispc1::triangle_bytes(f, level))
          throw nb::value_error("not enough bytes for the triangle");
        std::vector<uint16_t> out(mb::vertex_count(level));
        dispc1::decode_triangle(f, level, data.data(), layout, out.data());
        const size_t n = out.size();
        return owned_array(std::move(out), {n});
      },
      "format"_a, "level"_a, "data"_a, "layout"_a);
  m.def(
      "dispc1_encode_triangle",
      [](uint32_t format, uint32_t level, U16 ref, dispc1::Layout layout, dispc1::Strategy strategy) {
        const auto f = check_format(format);
        check_level(level, dispc1::kMaxLevel);
        check_values(ref, mb::vertex_count(level));
        std::string data(dispc1::triangle_bytes(f, level), '\0');
        std::vector<uint16_t> dec(mb::vertex_count(level));
        const uint64_t sse = dispc1::encode_triangle(f, level, ref.data(), layout, strategy,
                                                     reinterpret_cast<uint8_t*>(data.data()), dec.data());
        const size_t n = dec.size();
        return Encoded{nb::bytes(data.data(), data.size()), owned_array(std::move(dec), {n}), sse};
      },
      "format"_a, "level"_a, "ref"_a, "layout"_a, "strategy"_a);
}

// The mesh codec's phases: check the input, run the compressor, raise its failure, hand out.
struct MeshCall {
  U32 indices;
  Bytes levels;
  U16 values;
  U64 offsets_array;
  const uint64_t* offsets = nullptr;
  uint64_t needed = 0;  // values the levels need, back to back

  size_t triangles() const { return levels.shape(0); }

  void check() {
    const size_t t = triangles();
    if (indices.shape(0) != 3 * t) throw nb::value_error("indices must hold 3 vertex ids per triangle");
    if (t > UINT32_MAX) throw nb::value_error("too many triangles");
    for (size_t i = 0; i < t; ++i) {
      if (levels.data()[i] > dispc1::kMaxLevel) throw nb::value_error("DispC1 levels are 0..5");
      needed += mb::vertex_count(levels.data()[i]);
    }
    if (offsets) {
      if (offsets_array.shape(0) != t) throw nb::value_error("value_offsets needs one entry per triangle");
      for (size_t i = 0; i < t; ++i)
        if (offsets[i] + mb::vertex_count(levels.data()[i]) > values.shape(0))
          throw nb::value_error("a triangle's values lie outside the values array");
    } else if (values.shape(0) < needed) {
      throw nb::value_error("values holds fewer values than the levels need");
    }
  }
};

[[noreturn]] void raise_mesh_error(const dispc1::MeshResult& r, const std::vector<uint32_t>& conflicts) {
  using S = dispc1::MeshStatus;
  switch (r.status) {
    case S::LevelJump: {
      std::string msg = "neighbouring triangles differ by more than one subdivision level:";
      const uint32_t shown = std::min<uint32_t>(r.conflict_count, uint32_t(conflicts.size() / 2));
      for (uint32_t i = 0; i < shown; ++i)
        msg += " (" + std::to_string(conflicts[2 * i]) + ", " + std::to_string(conflicts[2 * i + 1]) + ")";
      if (r.conflict_count > shown) msg += " ... (" + std::to_string(r.conflict_count) + " pairs)";
      raise_error("InputError", r.status, msg);
    }
    case S::BadValue: raise_error("InputError", r.status, "UNORM11 values must be at most 2047");
    case S::BadLevel: raise_error("InputError", r.status, "DispC1 levels are 0..5");
    case S::NoFormat: raise_error("InputError", r.status, "no DispC1 block format is allowed");
    case S::Canceled: raise_error("Canceled", r.status, "canceled");
    default:
      raise_error("MicrobakeError", r.status,
                  "DispC1 mesh compression: the output buffer was smaller than compressed_bound() promised");
  }
}

nb::list histogram_list(const dispc1::MeshResult& r) {
  nb::list hist;
  for (uint32_t l = 0; l <= dispc1::kMaxLevel; ++l)
    for (uint32_t f = 1; f <= 3; ++f)
      if (r.histogram[l][f]) hist.append(nb::make_tuple(r.histogram[l][f], l, f));
  return hist;
}

CompressedMesh compress_mesh(U32 indices, Bytes levels, U16 values, nb::object value_offsets, dispc1::Layout layout,
                             dispc1::CompressOptions opt, nb::object cancel) {
  MeshCall call{indices, levels, values, {}};
  if (!value_offsets.is_none()) {
    call.offsets_array = nb::cast<U64>(value_offsets);
    call.offsets = call.offsets_array.data();
  }
  call.check();
  if (opt.lossless_boundary > 2)
    throw nb::value_error("lossless_boundary is 0 (off), 1 (all edge vertices) or 2 (even)");
  const size_t t = call.triangles();
  dispc1::MeshInput in{uint32_t(t), indices.data(), levels.data(), values.data(), call.offsets, layout};
  U32 cancel_array;
  opt.cancel = cancel_flag(cancel, cancel_array);
  const uint64_t bound = dispc1::compressed_bound(levels.data(), uint32_t(t), opt.formats);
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
  if (call.offsets || values.shape(0) != call.needed)  // values outside every triangle pass through
    std::memcpy(decoded.data, values.data(), values.shape(0) * sizeof(uint16_t));
  dispc1::MeshOutput out{data_ptr, bound, byte_offsets.data, block_formats.data, min_max.data, decoded.data};
  std::vector<uint32_t> conflicts(2 * 64);
  dispc1::MeshResult r;
  {
    nb::gil_scoped_release release;
    r = dispc1::compress_mesh(in, opt, out, conflicts.data(), 64);
  }
  if (r.status != dispc1::MeshStatus::Ok) raise_mesh_error(r, conflicts);
  const size_t nd = decoded.size;
  data = data_owner.release().ptr();
  if (_PyBytes_Resize(&data, Py_ssize_t(r.data_size)) != 0) throw nb::python_error();  // frees it on failure
  return CompressedMesh{
      nb::steal<nb::bytes>(data), byte_offsets.release({t}), block_formats.release({t}), min_max.release({t, 2}),
      decoded.release({nd}),      histogram_list(r),         r.edge_mismatches,          r.gate_failures};
}

nb::ndarray<nb::numpy, uint16_t> decompress_mesh(Bytes levels, Bytes data, U32 byte_offsets, U16 block_formats,
                                                 dispc1::Layout layout, uint32_t threads) {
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
    dispc1::decompress_mesh(uint32_t(t), levels.data(), data.data(), byte_offsets.data(), block_formats.data(), layout,
                            nullptr, values.data(), threads);
  }
  return owned_array(std::move(values), {size_t(total)});
}

}  // namespace

void bind_dispc1(nb::module_& m) {
  bind_types(m);
  bind_codec(m);
  m.def("dispc1_compress_mesh", &compress_mesh, "indices"_a, "levels"_a, "values"_a, "value_offsets"_a.none(),
        "layout"_a, "options"_a, "cancel"_a.none());
  m.def("dispc1_decompress_mesh", &decompress_mesh, "levels"_a, "data"_a, "byte_offsets"_a, "block_formats"_a,
        "layout"_a, "threads"_a);
}

}  // namespace microbake::binding
