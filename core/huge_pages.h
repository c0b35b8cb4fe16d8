// Large arrays on transparent huge pages. The pipeline's big arrays (decimation records, geodesic
// precomputation and windows, metric trees) are read at random, and on this kind of (virtual)
// machine a 4 KiB page fault costs several microseconds: 2 MiB pages cut both the TLB misses and
// the first-touch faults (measured in decimate.cpp, geodesic.cpp and metrics.cpp, where each
// user's threshold is chosen).
#pragma once

#include <cstddef>
#include <cstdlib>
#include <new>
#include <vector>

namespace pdemesh {

constexpr std::size_t kHugePageBytes = std::size_t{2} << 20;

// `bytes` rounded up to whole huge pages, 2 MiB aligned and marked for transparent huge pages
// where the kernel has them. Released with std::free. Throws std::bad_alloc.
void* allocate_huge_pages(std::size_t bytes);

// Blocks of kMinBytes or more come from allocate_huge_pages; smaller ones stay on ordinary pages,
// where rounding up to 2 MiB would waste more than the faults cost.
template <class T, std::size_t kMinBytes>
struct HugePageAllocator {
  using value_type = T;
  template <class U>
  struct rebind {
    using other = HugePageAllocator<U, kMinBytes>;
  };
  HugePageAllocator() = default;
  template <class U>
  HugePageAllocator(const HugePageAllocator<U, kMinBytes>&) noexcept {
  }  // NOLINT(google-explicit-constructor)
  T* allocate(std::size_t n) {
    const std::size_t bytes = n * sizeof(T);
    if (bytes < kMinBytes) return static_cast<T*>(::operator new (bytes, std::align_val_t{alignof(T)}));
    return static_cast<T*>(allocate_huge_pages(bytes));
  }
  void deallocate(T* p, std::size_t n) noexcept {
    if (n * sizeof(T) < kMinBytes)
      ::operator delete (p, std::align_val_t{alignof(T)});
    else
      std::free(p);
  }
  template <class U>
  bool operator==(const HugePageAllocator<U, kMinBytes>&) const noexcept {
    return true;
  }
};

template <class T, std::size_t kMinBytes>
using HugePageVector = std::vector<T, HugePageAllocator<T, kMinBytes>>;

}  // namespace pdemesh
