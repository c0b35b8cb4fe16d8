#include "server/upload_gate.h"

#include <algorithm>
#include <chrono>
#include <iterator>
#include <thread>

#include "server/util.h"

namespace pdemesh::server {

UploadGate::Pass& UploadGate::Pass::operator=(Pass&& o) noexcept {
  if (this != &o) {
    leave();
    gate_ = o.gate_;
    entry_ = o.entry_;
    small_ = o.small_;
    o.gate_ = nullptr;
  }
  return *this;
}

void UploadGate::Pass::received(std::uint64_t total_bytes) {
  if (gate_) entry_->bytes.store(total_bytes, std::memory_order_relaxed);
}

void UploadGate::Pass::finishing() {
  if (gate_) entry_->finishing.store(true, std::memory_order_relaxed);
}

void UploadGate::Pass::leave() {
  if (!gate_) return;
  std::lock_guard lock(gate_->mutex_);
  gate_->entries_.erase(entry_);
  gate_ = nullptr;
}

int UploadGate::counting_locked(double now) const {
  int n = 0;
  for (const Entry& e : entries_) {
    const double age = now - e.start;
    if (e.finishing.load(std::memory_order_relaxed) || age < kGraceSeconds ||
        static_cast<double>(e.bytes.load(std::memory_order_relaxed)) >= kActiveRate * age) {
      ++n;
    }
  }
  return n;
}

UploadGate::Pass UploadGate::enter(std::uint64_t content_length) {
  Pass pass;
  if (content_length <= kSmallUpload) {
    pass.small_ = true;
    return pass;
  }
  const double now = monotonic_seconds();
  // Counted and joined under one lock: a burst arriving at once must see its own members.
  std::lock_guard lock(mutex_);
  if (counting_locked(now) >= limit_) return pass;
  entries_.emplace_back().start = now;
  pass.gate_ = this;
  pass.entry_ = std::prev(entries_.end());
  return pass;
}

bool UploadGate::would_admit(std::uint64_t content_length) const {
  if (content_length <= kSmallUpload) return true;
  std::lock_guard lock(mutex_);
  return counting_locked(monotonic_seconds()) < limit_;
}

int UploadGate::counting() const {
  std::lock_guard lock(mutex_);
  return counting_locked(monotonic_seconds());
}

void DrainPace::take(std::size_t bytes) {
  double start = 0, now = 0;
  {
    std::lock_guard lock(mutex_);
    now = monotonic_seconds();
    start = std::max(now, next_);
    next_ = start + static_cast<double>(bytes) / rate_;
  }
  if (start > now) std::this_thread::sleep_for(std::chrono::duration<double>(start - now));
}

}  // namespace pdemesh::server
