// What the binding files share: array types, argument checks, output arrays, and the
// exceptions of microbake.errors raised with a native reason code.
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <algorithm>
#include <cstdint>
#include <initializer_list>
#include <new>
#include <string>
#include <utility>
#include <vector>

#include "microbake/bird_curve.h"
#include "microbake/pages.h"

namespace microbake::binding {

namespace nb = nanobind;

using Bytes = nb::ndarray<const uint8_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using U32 = nb::ndarray<const uint32_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using U64 = nb::ndarray<const uint64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using U16 = nb::ndarray<const uint16_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using F32 = nb::ndarray<const float, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using F64 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

inline void check_level(uint32_t level, uint32_t max_level = kMaxBaryLevel) {
  if (level > max_level)
    throw nb::value_error(
        ("subdivision level " + std::to_string(level) + " is above " + std::to_string(max_level)).c_str());
}

inline void check_index(uint64_t index, uint64_t count, const char* what) {
  if (index >= count) throw nb::index_error((std::string(what) + " index out of range").c_str());
}

// A numpy array that owns the vector's storage.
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
    block->base = allocate_pages(block->bytes);
    if (!block->base) {
      delete block;
      throw std::bad_alloc();
    }
    data = static_cast<T*>(block->base);
  }
  RawArray(const RawArray&) = delete;
  RawArray& operator=(const RawArray&) = delete;
  ~RawArray() {
    if (block) destroy(block);
  }
  static void destroy(Block* b) noexcept {
    release_pages(b->base, b->bytes);
    delete b;
  }
  nb::ndarray<nb::numpy, T> release(std::initializer_list<size_t> shape) {
    Block* b = block;
    block = nullptr;
    nb::capsule owner(b, [](void* q) noexcept { destroy(static_cast<Block*>(q)); });
    return nb::ndarray<nb::numpy, T>(data, shape, owner);
  }
};

// The caller-owned cancel flag: None or a uint32 array of one element (CancelToken._flag).
inline const uint32_t* cancel_flag(const nb::object& cancel, U32& keep) {
  if (cancel.is_none()) return nullptr;
  keep = nb::cast<U32>(cancel);
  if (keep.shape(0) < 1) throw nb::value_error("cancel is a uint32 array of one element");
  return keep.data();
}

// Raises microbake.errors.<error> (InputError, Canceled, MicrobakeError) with `message`
// and the native reason code as its `code` attribute. Needs the GIL.
template <class Code>
[[noreturn]] void raise_error(const char* error, Code code, const std::string& message) {
  nb::object cls = nb::module_::import_("microbake.errors").attr(error);
  nb::object exc = cls(nb::str(message.c_str()), nb::arg("code") = code);
  PyErr_SetObject(cls.ptr(), exc.ptr());
  throw nb::python_error();
}

}  // namespace microbake::binding
