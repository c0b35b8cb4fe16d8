// Containers of the exact geodesics (core/geodesic*.cpp): a monotone queue, pools and arrays
// whose growth and first touch were measured to matter in a full propagation.
#pragma once

#include <algorithm>
#include <array>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <iterator>
#include <new>
#include <vector>

#include "core/huge_pages.h"

namespace pdemesh::geodesic {

struct QueueEntry {
  double key;
  std::uint32_t id;  // window id, or vertex id | kVertexEventBit
  std::uint32_t version;
};

// Monotone priority queue of queue entries (a radix heap, Ahuja-Mehlhorn-Orlin-Tarjan): the keys
// popped by the propagation never decrease, so an entry only needs the bucket of the highest bit
// in which its key differs from the last key popped. A push is one bit scan, an append and a
// running minimum; a pop takes the lowest non-empty bucket, makes its smallest key the new "last"
// and spreads the bucket into lower ones (each entry moves down a few times in all). It replaced
// a four-ary heap whose sift-downs were a fifth of a full propagation (three other queues were
// 3-8 % slower: docs/decisions/geodesic.md). Entries of equal key pop last in, first out: a fixed
// order, so results are reproducible, and exactness does not depend on how ties are broken. The
// few entries pushed below the last key popped (a pseudo-source pops at its delayed key, kTie,
// and can emit windows nearer than that) wait in a small side heap that is always popped first.
class RadixQueue {
 public:
  bool empty() const { return n_ == 0; }
  void clear() {
    for (int b = 0; b < kBuckets; ++b) buckets_[b].clear();
    std::fill(std::begin(bucket_min_), std::end(bucket_min_), kNone);
    nonempty_ = 0;
    below_.clear();
    last_ = 0;
    n_ = 0;
  }
  QueueEntry top() {
    if (!below_.empty()) return decode(below_.front());
    settle();
    return decode(buckets_[0].back());
  }
  void push(const QueueEntry& q) {
    const Entry e{std::bit_cast<std::uint64_t>(q.key + 0.0), q.id, q.version};
    ++n_;
    if (e.key < last_) {
      below_.push_back(e);
      std::push_heap(below_.begin(), below_.end(), later);
      return;
    }
    put(e);
  }
  void pop() {
    --n_;
    if (!below_.empty()) {
      std::pop_heap(below_.begin(), below_.end(), later);
      below_.pop_back();
      return;
    }
    settle();
    buckets_[0].pop_back();
    if (buckets_[0].empty()) nonempty_ &= ~std::uint64_t{1};
  }

 private:
  // The key's bits sort as the key (a non-negative double).
  struct Entry {
    std::uint64_t key;
    std::uint32_t id, version;
  };
  // Keys are non-negative, so their top (sign) bit never differs: 64 buckets suffice.
  static constexpr int kBuckets = 64;
  static constexpr std::uint64_t kNone = ~std::uint64_t{0};
  static bool later(const Entry& a, const Entry& b) { return a.key > b.key; }
  static QueueEntry decode(const Entry& e) { return {std::bit_cast<double>(e.key), e.id, e.version}; }
  // Bucket 0 holds entries whose key equals last_; bucket b > 0 those whose highest bit differing
  // from last_ is bit b - 1.
  int bucket_of(std::uint64_t key) const { return key == last_ ? 0 : 64 - std::countl_zero(key ^ last_); }
  void put(const Entry& e) {
    const int b = bucket_of(e.key);
    buckets_[b].push_back(e);
    bucket_min_[b] = std::min(bucket_min_[b], e.key);
    nonempty_ |= std::uint64_t{1} << b;
  }
  // Makes bucket 0 non-empty (the queue is not empty and below_ is).
  void settle() {
    if (!buckets_[0].empty()) return;
    const int b = std::countr_zero(nonempty_);
    last_ = bucket_min_[b];
    bucket_min_[b] = kNone;
    nonempty_ &= ~(std::uint64_t{1} << b);
    // Every entry of the bucket now differs from last_ below bit b - 1, so it moves to a lower
    // bucket (the smallest to bucket 0); the bucket is swapped out first because put() never
    // writes back into it.
    scratch_.swap(buckets_[b]);
    for (const Entry& e : scratch_) put(e);
    scratch_.clear();
  }
  std::array<std::vector<Entry>, kBuckets> buckets_;
  std::array<std::uint64_t, kBuckets> bucket_min_ = [] {
    std::array<std::uint64_t, kBuckets> m{};
    m.fill(kNone);
    return m;
  }();
  std::uint64_t nonempty_ = 0;  // bit b: bucket b is not empty
  std::vector<Entry> below_, scratch_;
  std::uint64_t last_ = 0;
  std::size_t n_ = 0;
};

// Intervals on an edge, few enough that a small inline array beats std::vector. Left
// uninitialised on purpose: only the first n entries are ever read, and zeroing 512 bytes per
// temporary was a measurable part of the trimming step.
struct Intervals {
  std::array<std::array<double, 2>, 32> v;
  int n = 0;
  // On overflow the last interval is stretched instead: a window kept where another is shorter
  // only costs work, a dropped piece would leave a hole in the front.
  void add(double a, double b) {
    if (n < static_cast<int>(v.size())) {
      v[n++] = {a, b};
    } else {
      v[n - 1][1] = std::max(v[n - 1][1], b);
    }
  }
  // Removes [a, b] from every interval.
  void subtract(double a, double b, double min_width) {
    Intervals out;
    for (int i = 0; i < n; ++i) {
      const double lo = v[i][0], hi = v[i][1];
      if (b <= lo || a >= hi) {
        out.add(lo, hi);
        continue;
      }
      if (a - lo > min_width) out.add(lo, a);
      if (hi - b > min_width) out.add(b, hi);
    }
    n = out.n;
    std::copy(out.v.begin(), out.v.begin() + out.n, v.begin());
  }
};

// An edge's windows are disjoint; each edge keeps them sorted by position in a contiguous run of
// these entries, so an insertion scans a few packed ends and reads only the windows it overlaps
// (following a per-edge linked list missed the cache at almost every window). The start of a
// window is not stored: the previous entry's end bounds it, and the windows an insertion reads
// hold it (16-byte entries instead of 24: the runs' memory is first touched by the first query).
struct SlotEntry {
  double b1;
  std::uint32_t id;
};

// Runs of SlotEntry carved from fixed chunks (never moved, so no copying growth). A run that
// outgrows its room moves to one twice as large; the old run goes to a free list of its size and
// is reused by the next edge that needs that size, so the live runs stay packed. The memory is
// kept across queries, like the window pool's.
class SlotArena {
 public:
  static constexpr int kClasses = 26;  // room for 4 << k entries, k < kClasses
  SlotArena() = default;
  SlotArena(const SlotArena&) = delete;
  SlotArena& operator=(const SlotArena&) = delete;
  ~SlotArena() {
    for (SlotEntry* c : chunks_) std::free(c);
    for (SlotEntry* c : big_) std::free(c);
  }
  static std::uint32_t capacity(int cap_class) { return 4u << cap_class; }
  void clear() {
    chunk_ = 0;
    used_ = 0;
    for (auto& f : free_) f.clear();
    for (SlotEntry* c : big_) std::free(c);
    big_.clear();
  }
  SlotEntry* allocate(int cap_class) {
    if (cap_class >= kClasses) throw std::bad_alloc();
    if (!free_[cap_class].empty()) {
      SlotEntry* r = free_[cap_class].back();
      free_[cap_class].pop_back();
      return r;
    }
    const std::size_t cap = capacity(cap_class);
    if (cap > kChunkEntries) {  // a run longer than a chunk (pathological): a block of its own
      big_.push_back(raw_block(cap * sizeof(SlotEntry)));
      return big_.back();
    }
    if (used_ + cap > kChunkEntries) ++chunk_, used_ = 0;
    if (chunk_ >= chunks_.size()) chunks_.push_back(raw_block(kChunkEntries * sizeof(SlotEntry)));
    SlotEntry* r = chunks_[chunk_] + used_;
    used_ += cap;
    return r;
  }
  void release(SlotEntry* run, int cap_class) { free_[cap_class].push_back(run); }

 private:
  static constexpr std::size_t kChunkEntries = kHugePageBytes / sizeof(SlotEntry);  // one huge page
  static SlotEntry* raw_block(std::size_t bytes) {
    return static_cast<SlotEntry*>(allocate_huge_pages(bytes));
  }
  std::vector<SlotEntry*> chunks_, big_;
  std::array<std::vector<SlotEntry*>, kClasses> free_;
  std::size_t chunk_ = 0, used_ = 0;
};

// A growable array of trivially copyable values whose push_back is a store and an increment (the
// growth is out of line): std::vector's was not inlined in the front method's loops, and its calls
// were a twentieth of a propagation.
template <class T>
class PodVector {
 public:
  PodVector() = default;
  PodVector(const PodVector&) = delete;
  PodVector& operator=(const PodVector&) = delete;
  ~PodVector() { std::free(data_); }
  void clear() { size_ = 0; }
  std::size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  T& operator[](std::size_t i) { return data_[i]; }
  const T& operator[](std::size_t i) const { return data_[i]; }
  T& back() { return data_[size_ - 1]; }
  void push_back(const T& v) {
    if (size_ == capacity_) grow();
    data_[size_++] = v;
  }
  void pop_back() { --size_; }
  T* begin() { return data_; }
  T* end() { return data_ + size_; }
  const T* begin() const { return data_; }
  const T* end() const { return data_ + size_; }

 private:
  [[gnu::noinline]] void grow() {
    const std::size_t capacity = capacity_ == 0 ? 64 : 2 * capacity_;
    T* data = static_cast<T*>(std::realloc(data_, capacity * sizeof(T)));
    if (data == nullptr) throw std::bad_alloc();
    data_ = data;
    capacity_ = capacity;
  }
  T* data_ = nullptr;
  std::size_t size_ = 0, capacity_ = 0;
};

// The large arrays (mesh precomputation, per-vertex and per-edge query state) are on huge pages
// from 512 KiB up (core/huge_pages.h): first-touch page faults of 4 KiB pages were about half of
// building the solver on bunny_hr (the layout builds one per run).
template <class T>
using BigVector = HugePageVector<T, std::size_t{512} << 10>;

}  // namespace pdemesh::geodesic
