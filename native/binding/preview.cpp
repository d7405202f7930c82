// microbake._native: the OMM preview rasteriser (omm_preview.h). numpy arrays in, one numpy
// array out; a bad argument raises ValueError naming the primitive.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <cstdint>
#include <cstdlib>
#include <string>
#include <tuple>
#include <vector>

#include "bindings.h"
#include "microbake/omm_preview.h"

namespace nb = nanobind;
using namespace nb::literals;
namespace omm = microbake::omm;

namespace {

using Bytes = nb::ndarray<const uint8_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using U32 = nb::ndarray<const uint32_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using I32 = nb::ndarray<const int32_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using F32 = nb::ndarray<const float, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
// (indices, uvs, omm indices, descriptor bytes, array bytes) of one baked primitive
using Primitive = std::tuple<U32, F32, I32, Bytes, Bytes>;

nb::ndarray<nb::numpy, uint8_t> render(const std::vector<Primitive>& primitives, uint32_t size, uint32_t threads) {
  if (size == 0 || size > omm::kMaxPreviewSize)
    throw nb::value_error(("preview size must be 1.." + std::to_string(omm::kMaxPreviewSize)).c_str());
  std::vector<omm::PreviewPrimitive> in;
  for (size_t k = 0; k < primitives.size(); ++k) {
    const auto& [indices, uvs, omm_indices, descriptors, array] = primitives[k];
    const std::string where = "primitive " + std::to_string(k) + ": ";
    const size_t t = omm_indices.shape(0);
    if (indices.shape(0) != 3 * t) throw nb::value_error((where + "indices need 3 entries per triangle").c_str());
    if (uvs.shape(0) % 2) throw nb::value_error((where + "uvs hold (u, v) pairs").c_str());
    if (descriptors.shape(0) % 8) throw nb::value_error((where + "descriptors are 8-byte records").c_str());
    in.push_back({uint32_t(t), indices.data(), uint32_t(uvs.shape(0) / 2), uvs.data(), omm_indices.data(),
                  uint32_t(descriptors.shape(0) / 8), descriptors.data(), array.data(), array.shape(0)});
  }
  auto* pixels = static_cast<uint8_t*>(std::malloc(size_t(size) * size));
  if (!pixels) throw std::bad_alloc();
  nb::capsule owner(pixels, [](void* p) noexcept { std::free(p); });
  omm::PreviewStatus st;
  {
    nb::gil_scoped_release release;
    st = omm::render_preview(in.data(), uint32_t(in.size()), omm::PreviewOptions{size, threads}, pixels);
  }
  switch (st) {
    case omm::PreviewStatus::Ok: break;
    case omm::PreviewStatus::BadIndex: throw nb::value_error("a triangle index is outside the UV array");
    case omm::PreviewStatus::BadOmmIndex:
      throw nb::value_error("an OMM index is outside the descriptors (or below -4)");
    case omm::PreviewStatus::BadDescriptor:
      throw nb::value_error("a descriptor has a bad level or format, or its block lies outside the array");
    default: throw nb::value_error("bad preview size");
  }
  return nb::ndarray<nb::numpy, uint8_t>(pixels, {size_t(size), size_t(size)}, owner);
}

}  // namespace

void microbake::binding::bind_preview(nb::module_& m) {
  m.attr("MAX_PREVIEW_SIZE") = omm::kMaxPreviewSize;
  m.def("omm_render_preview", &render, "primitives"_a, "size"_a, "threads"_a,
        "size x size uint8: 0 where no triangle covers the pixel centre, else 1 + the state there");
}
