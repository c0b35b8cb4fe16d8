#include "core/huge_pages.h"

#include <algorithm>

#ifdef __linux__
#include <sys/mman.h>
#endif

namespace pdemesh {

void* allocate_huge_pages(std::size_t bytes) {
  const std::size_t rounded =
      (std::max<std::size_t>(bytes, 1) + kHugePageBytes - 1) / kHugePageBytes * kHugePageBytes;
  void* p = std::aligned_alloc(kHugePageBytes, rounded);
  if (p == nullptr) throw std::bad_alloc();
#ifdef MADV_HUGEPAGE
  madvise(p, rounded, MADV_HUGEPAGE);  // advice only: without it the block is still usable
#endif
  return p;
}

}  // namespace pdemesh
