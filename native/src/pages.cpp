// Zero-filled buffers backed by populated (huge) pages: see pages.h.

#include "microbake/pages.h"

#include <algorithm>
#include <cstdint>
#include <cstdlib>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace microbake {
namespace {

constexpr size_t kMapThreshold = size_t(4) << 20;
constexpr size_t kHuge = size_t(2) << 20;

size_t mapped_bytes(size_t bytes) {
  return (bytes + kHuge - 1) / kHuge * kHuge;
}

}  // namespace

void* allocate_pages(size_t bytes, bool zero) {
  if (bytes == 0) bytes = 1;
#if defined(__linux__)
  if (bytes >= kMapThreshold) {
    // Over-map by one huge page, then trim to a 2 MiB-aligned range so every page of it can
    // be a huge page.
    const size_t len = mapped_bytes(bytes);
    void* raw = mmap(nullptr, len + kHuge, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (raw == MAP_FAILED) return nullptr;
    const uintptr_t base = reinterpret_cast<uintptr_t>(raw);
    const uintptr_t aligned = (base + kHuge - 1) / kHuge * kHuge;
    if (aligned > base) munmap(raw, aligned - base);
    const uintptr_t end = base + len + kHuge;
    if (end > aligned + len) munmap(reinterpret_cast<void*>(aligned + len), end - (aligned + len));
    void* p = reinterpret_cast<void*>(aligned);
#if defined(MADV_HUGEPAGE)
    madvise(p, len, MADV_HUGEPAGE);  // advisory: without THP the pages stay 4 KiB
#endif
    // One thread populates: two populating halves at once were measured to stall for tens
    // of milliseconds on this project's VMs (the kernel's huge-page allocation contends).
#if defined(MADV_POPULATE_WRITE)
    if (madvise(p, len, MADV_POPULATE_WRITE) == 0) return p;
#endif
    // Kernels before 5.14: touch one byte per page (the mapping is zero already).
    volatile char* c = static_cast<char*>(p);
    for (size_t i = 0; i < len; i += 4096) c[i] = 0;
    return p;
  }
#endif
  return zero ? std::calloc(1, bytes) : std::malloc(bytes);
}

void release_pages(void* p, size_t bytes) {
  if (!p) return;
  if (bytes == 0) bytes = 1;
#if defined(__linux__)
  if (bytes >= kMapThreshold) {
    munmap(p, mapped_bytes(bytes));
    return;
  }
#endif
  std::free(p);
}

}  // namespace microbake
