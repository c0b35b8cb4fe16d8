// Admission of uploads by the work they bring now (issue 17, item 6). A large upload costs the
// server its body (hash, staging write, fsync) and a validation process; on a small machine a
// burst of them shares the cores and every one of them is accepted late. The gate lets in at most
// `limit` uploads that are doing that work at once; one more is refused at once (503 with
// Retry-After, before its body is read) instead of being accepted seconds later.
//
// An upload counts while it is young, while its body arrives fast, and from its last byte until
// its answer (sync and validation). A body that trickles costs the server nothing and stops
// counting after the grace period, so a thousand slow clients cannot close the gate (the minimum
// transfer rate cuts them); small uploads pass and never count (their work is negligible).
#pragma once

#include <atomic>
#include <cstdint>
#include <list>
#include <mutex>

namespace pdemesh::server {

class UploadGate {
 public:
  // Bodies up to this size pass the gate without counting.
  static constexpr std::uint64_t kSmallUpload = 256 * 1024;
  // A body arriving slower than this (bytes per second, averaged since it was let in) after the
  // grace period does not count: the server spends next to nothing on it. Both are lenient, so an
  // upload that is slow only because the machine is busy (its reader thread not scheduled) still
  // counts: 4x the default minimum upload rate, and a second.
  static constexpr double kActiveRate = 64 * 1024;
  static constexpr double kGraceSeconds = 1.0;

 private:
  struct Entry {
    double start = 0;
    std::atomic<std::uint64_t> bytes{0};
    std::atomic<bool> finishing{false};
  };

 public:
  // One admitted upload, from its admission to its answer. Movable, not copyable.
  class Pass {
   public:
    Pass() = default;
    Pass(Pass&& o) noexcept : gate_(o.gate_), entry_(o.entry_), small_(o.small_) { o.gate_ = nullptr; }
    Pass& operator=(Pass&& o) noexcept;
    Pass(const Pass&) = delete;
    Pass& operator=(const Pass&) = delete;
    ~Pass() { leave(); }

    explicit operator bool() const { return gate_ != nullptr || small_; }
    void received(std::uint64_t total_bytes);  // body bytes so far
    void finishing();                          // the body is complete; sync and validation follow
    void leave();

   private:
    friend class UploadGate;
    UploadGate* gate_ = nullptr;
    std::list<Entry>::iterator entry_{};
    bool small_ = false;
  };

  explicit UploadGate(int limit) : limit_(limit < 1 ? 1 : limit) {}

  // A pass, or an empty one (false) when `limit` uploads already count.
  Pass enter(std::uint64_t content_length);
  // Whether enter() would let an upload of this size in now (for Expect: 100-continue).
  bool would_admit(std::uint64_t content_length) const;
  int counting() const;  // uploads that count now

 private:
  int counting_locked(double now) const;

  const int limit_;
  mutable std::mutex mutex_;
  std::list<Entry> entries_;
};

// The bodies of refused uploads are read before the answer (a client that does not send Expect:
// 100-continue writes all of it before it reads anything), and in a burst they are most of the
// bytes: fifty clients refused at once push 250 MB. They are taken at a bounded total rate, so the
// accepted uploads keep the cores; a refusal is answered later instead.
class DrainPace {
 public:
  explicit DrainPace(double bytes_per_second) : rate_(bytes_per_second) {}
  void take(std::size_t bytes);  // returns once these bytes fit the rate (sleeps meanwhile)

 private:
  const double rate_;
  std::mutex mutex_;
  double next_ = 0;  // when the rate allows the next byte (monotonic seconds)
};

}  // namespace pdemesh::server
