// Large zero-filled buffers for arrays that parallel loops fill.
//
// A fresh buffer of many 4 KiB pages costs one page fault per page on first touch; inside
// a parallel loop the threads take those faults in turn, and serially the kernel zeroes
// one page per fault. On Linux, buffers of 4 MiB and more are mapped 2 MiB-aligned with
// transparent huge pages requested (MADV_HUGEPAGE) and populated up front
// (MADV_POPULATE_WRITE, or one touch per page on kernels without it), so the fault cost is
// paid once in bulk and later passes take fewer TLB misses (docs/benchmarks.md). Smaller
// buffers come from calloc, or from malloc when the caller fills every byte itself (zero =
// false: no serial zero-fill of memory the parallel loops write anyway).
#pragma once

#include <cstddef>

namespace microbake {

// `bytes` bytes (at least one), zero-filled unless `zero` is false (then the content is
// unspecified), or nullptr when out of memory.
void* allocate_pages(size_t bytes, bool zero = true);

// Releases what allocate_pages(bytes) returned; `bytes` must be the same value.
void release_pages(void* p, size_t bytes);

}  // namespace microbake
