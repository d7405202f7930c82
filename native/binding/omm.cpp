// microbake._native, OMM part: the opacity micromap baker and its exact alpha ranges.
// OmmBakeOptions is omm::BakeOptions field by field (a new one holds the C++ initialisers,
// which microbake.omm reads as its defaults); OmmBake is the result by name; failures raise
// microbake.errors exceptions whose `code` is the OmmBakeStatus.
#include "microbake/omm.h"

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <memory>
#include <string>
#include <vector>

#include "bindings.h"
#include "common.h"

namespace microbake::binding {
namespace {

using namespace nb::literals;
namespace omm = microbake::omm;

using Image2D = nb::ndarray<nb::ndim<2>, nb::c_contig, nb::device::cpu>;  // float32 or uint8
using Progress = nb::ndarray<uint64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

// The outputs of one bake, by name.
struct Bake {
  omm::BakeResult result;
  nb::bytes array;        // the blocks back to back
  nb::bytes descriptors;  // 8 bytes per OMM
  nb::ndarray<nb::numpy, int32_t> indices;
};

void bind_enums(nb::module_& m) {
  nb::enum_<omm::Compare>(m, "OmmCompare", "omm::Compare: opaque when alpha > cutoff or alpha >= cutoff")
      .value("Greater", omm::Compare::Greater)
      .value("GreaterEqual", omm::Compare::GreaterEqual);
  nb::enum_<omm::Filter>(m, "OmmFilter", "omm::Filter: the sampler's filter")
      .value("Nearest", omm::Filter::Nearest)
      .value("Linear", omm::Filter::Linear);
  nb::enum_<omm::Address>(m, "OmmAddress", "omm::Address: the sampler's address mode (NVIDIA OMM SDK numbers)")
      .value("Wrap", omm::Address::Wrap)
      .value("Mirror", omm::Address::Mirror)
      .value("Clamp", omm::Address::Clamp)
      .value("Border", omm::Address::Border)
      .value("MirrorOnce", omm::Address::MirrorOnce);
  nb::enum_<omm::Format>(m, "OmmFormat", "omm::Format: the block format (VkOpacityMicromapFormatEXT numbers)")
      .value("TwoState", omm::Format::TwoState)
      .value("FourState", omm::Format::FourState);
  nb::enum_<omm::Promotion>(m, "OmmPromotion", "omm::Promotion: what the 2-state format makes of an unknown")
      .value("Nearest", omm::Promotion::Nearest)
      .value("ForceOpaque", omm::Promotion::ForceOpaque)
      .value("ForceTransparent", omm::Promotion::ForceTransparent);
  nb::enum_<omm::BakeStatus>(m, "OmmBakeStatus", nb::is_arithmetic(),
                             "omm::BakeStatus: why a bake failed (the `code` of its error)")
      .value("Ok", omm::BakeStatus::Ok)
      .value("BadLevel", omm::BakeStatus::BadLevel)
      .value("BadIndex", omm::BakeStatus::BadIndex)
      .value("BadImage", omm::BakeStatus::BadImage)
      .value("BufferTooSmall", omm::BakeStatus::BufferTooSmall)
      .value("Canceled", omm::BakeStatus::Canceled);
}

void bind_classes(nb::module_& m) {
  using O = omm::BakeOptions;
  nb::class_<O>(m, "OmmBakeOptions", "omm::BakeOptions; a new one holds the C++ defaults")
      .def(nb::init<>())
      .def_rw("cutoff", &O::cutoff, "The alpha cutoff")
      .def_rw("compare", &O::compare, "Opaque when alpha > cutoff (Greater) or >= cutoff (GreaterEqual)")
      .def_rw("opaque_above", &O::opaque_above, "False: the side below the cutoff is the opaque one")
      .def_rw("filter", &O::filter, "The sampler's filter")
      .def_rw("address_u", &O::address_u, "The address mode along u")
      .def_rw("address_v", &O::address_v, "The address mode along v")
      .def_rw("border_alpha", &O::border_alpha, "Alpha outside the image under Border addressing")
      .def_rw("format", &O::format, "The block format")
      .def_rw("promotion", &O::promotion, "What the 2-state format makes of an unknown micro-triangle")
      .def_rw("special_indices", &O::special_indices, "Uniform blocks become special indices")
      .def_rw("dedup", &O::dedup, "Identical UV triangles bake once, identical blocks share an OMM")
      .def_rw("threads", &O::threads, "0 or 1: one thread (at most the CPUs); the output never depends on it");

  nb::class_<Bake>(m, "OmmBake", "The outputs of omm_bake")
      .def_ro("array", &Bake::array, "The blocks back to back")
      .def_ro("descriptors", &Bake::descriptors, "8 bytes per OMM: u32 offset, u16 level, u16 format")
      .def_ro("indices", &Bake::indices, nb::rv_policy::reference,
              "Per mesh triangle: the OMM index or a special index")
      .def_prop_ro(
          "states",
          [](const Bake& b) {
            const uint64_t* s = b.result.states;
            return nb::make_tuple(s[0], s[1], s[2], s[3]);
          },
          "Micro-triangles per state (T, O, UT, UO) over all mesh triangles, before 2-state promotion")
      .def_prop_ro(
          "omm_count", [](const Bake& b) { return b.result.omm_count; }, "OMMs (descriptors)")
      .def_prop_ro(
          "nonfinite_triangles", [](const Bake& b) { return b.result.nonfinite_triangles; },
          "Triangles with NaN/Inf UVs (special index -4)")
      .def_prop_ro("bakes", [](const Bake& b) { return b.result.bakes; }, "Distinct (UV triangle, level) pairs baked");
}

// ---- the phases of omm_bake ----

void check_mesh(const U32& indices, const F32& uvs, const Bytes& levels) {
  const size_t t = levels.shape(0);
  if (indices.shape(0) != 3 * t) throw nb::value_error("indices needs 3 entries per triangle");
  if (uvs.shape(0) % 2) throw nb::value_error("uvs holds (u, v) pairs");
  if (t > UINT32_MAX || uvs.shape(0) / 2 > UINT32_MAX) throw nb::value_error("too many triangles or UVs");
  for (size_t i = 0; i < t; ++i)
    if (levels.data()[i] > omm::kMaxLevel)
      throw nb::value_error(
          ("triangle " + std::to_string(i) + ": subdivision level " + std::to_string(levels.data()[i]) + " is above 12")
              .c_str());
}

std::vector<omm::Image> images_of(const std::vector<Image2D>& images) {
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

uint64_t* progress_counter(const nb::object& progress) {
  if (progress.is_none()) return nullptr;
  auto p = nb::cast<Progress>(progress);
  if (p.shape(0) < 2) throw nb::value_error("progress is a uint64 array of two elements (done, total)");
  return p.data();
}

[[noreturn]] void raise_bake_error(omm::BakeStatus status) {
  using S = omm::BakeStatus;
  switch (status) {
    case S::BadIndex: raise_error("InputError", status, "a triangle index is outside the UV array");
    case S::BadLevel: raise_error("InputError", status, "a subdivision level is above 12");
    case S::BadImage:
      raise_error("InputError", status,
                  "no alpha image, or one with no texels or without exactly one of float / byte texels");
    case S::Canceled: raise_error("Canceled", status, "canceled");
    default:
      raise_error("MicrobakeError", status,
                  "opacity micromap bake: the array buffer was smaller than array_bound() promised");
  }
}

Bake bake(U32 indices, F32 uvs, Bytes levels, const std::vector<Image2D>& images, omm::BakeOptions opt,
          nb::object progress, nb::object cancel) {
  check_mesh(indices, uvs, levels);
  const uint32_t t = uint32_t(levels.shape(0));
  U32 cancel_array;
  opt.cancel = cancel_flag(cancel, cancel_array);
  const std::vector<omm::Image> imgs = images_of(images);
  omm::BakeInput in{t,           indices.data(),       uint32_t(uvs.shape(0) / 2), uvs.data(), levels.data(),
                    imgs.data(), uint32_t(imgs.size())};
  const uint64_t bound = omm::array_bound(levels.data(), t, opt.format);
  std::unique_ptr<uint8_t[]> array(new uint8_t[std::max<uint64_t>(1, bound)]);
  std::unique_ptr<uint8_t[]> desc(new uint8_t[std::max<size_t>(1, 8 * size_t(t))]);
  RawArray<int32_t> index(t);
  omm::BakeOutput out{array.get(), bound, desc.get(), index.data, progress_counter(progress)};
  Bake b;
  {
    nb::gil_scoped_release release;
    b.result = omm::bake(in, opt, out);
  }
  if (b.result.status != omm::BakeStatus::Ok) raise_bake_error(b.result.status);
  b.array = nb::bytes(array.get(), b.result.array_size);
  b.descriptors = nb::bytes(desc.get(), 8 * size_t(b.result.omm_count));
  b.indices = index.release({size_t(t)});
  return b;
}

nb::tuple alpha_ranges(F64 uv, const std::vector<Image2D>& images, const omm::BakeOptions& opt) {
  if (uv.shape(0) % 6) throw nb::value_error("uv holds 6 coordinates per triangle");
  const size_t n = uv.shape(0) / 6;
  if (n > UINT32_MAX) throw nb::value_error("too many triangles");
  const std::vector<omm::Image> imgs = images_of(images);
  RawArray<double> lo(n), hi(n);
  {
    nb::gil_scoped_release release;
    omm::alpha_ranges(uint32_t(n), uv.data(), imgs.data(), uint32_t(imgs.size()), opt, lo.data, hi.data);
  }
  return nb::make_tuple(lo.release({n}), hi.release({n}));
}

}  // namespace

void bind_omm(nb::module_& m) {
  bind_enums(m);
  bind_classes(m);
  m.def("omm_bake", &bake, "indices"_a, "uvs"_a, "levels"_a, "images"_a, "options"_a, "progress"_a.none(),
        "cancel"_a.none());
  m.def("omm_alpha_ranges", &alpha_ranges, "uv"_a, "images"_a, "options"_a);
}

}  // namespace microbake::binding
