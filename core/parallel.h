// parallel_for: the one way core/ spreads independent work (patches, grid points, distance
// queries) over threads. Dynamic scheduling through an atomic counter, because patch costs vary by
// 10x (patch sizes differ) and a static split leaves one core idle at the end.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <thread>
#include <vector>

namespace pdemesh {

inline int resolve_thread_count(int requested) {
  if (requested > 0) return requested;
  const unsigned hw = std::thread::hardware_concurrency();
  return hw == 0 ? 1 : static_cast<int>(hw);
}

// Calls body(i) for every i in [0, count), on up to `threads` threads (0 = all cores), handing out
// chunks of `grain` indices. Returns false when `cancel` was raised before all work was handed out.
// An exception thrown by body is rethrown on the calling thread after all threads have joined.
template <class Body>
bool parallel_for(std::size_t count, int threads, Body&& body, std::size_t grain = 1,
                  const std::atomic<bool>* cancel = nullptr) {
  grain = std::max<std::size_t>(grain, 1);
  const int n_threads =
      static_cast<int>(std::min<std::size_t>(resolve_thread_count(threads), (count + grain - 1) / grain));
  std::atomic<std::size_t> next{0};
  std::atomic<bool> canceled{false};
  std::exception_ptr failure;
  std::atomic<bool> failed{false};
  auto worker = [&]() {
    for (;;) {
      if (failed.load(std::memory_order_relaxed)) return;
      if (cancel && cancel->load(std::memory_order_relaxed)) {
        canceled.store(true);
        return;
      }
      const std::size_t begin = next.fetch_add(grain);
      if (begin >= count) return;
      const std::size_t end = std::min(count, begin + grain);
      try {
        for (std::size_t i = begin; i < end; ++i) body(i);
      } catch (...) {
        if (!failed.exchange(true)) failure = std::current_exception();
        return;
      }
    }
  };
  if (n_threads <= 1) {
    worker();
  } else {
    std::vector<std::thread> pool;
    pool.reserve(n_threads - 1);
    for (int t = 1; t < n_threads; ++t) pool.emplace_back(worker);
    worker();
    for (auto& t : pool) t.join();
  }
  if (failure) std::rethrow_exception(failure);
  return !canceled.load();
}

}  // namespace pdemesh
