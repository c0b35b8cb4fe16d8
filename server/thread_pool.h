// The connection pool behind GuardedServer: one thread per open connection, grown on demand up to
// a cap and shrunk when idle, each with a small stack. cpp-httplib runs a connection's whole
// keep-alive loop (and an SSE stream's whole life) on the thread that took it, so a fixed pool of
// 64 let 64 slow uploads or 64 viewers shut everyone else out; why a growable pool and not an
// event loop, with the measurements: docs/decisions/slow_clients.md.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>

#include <httplib.h>

namespace pdemesh::server {

struct ThreadPoolOptions {
  std::size_t max_threads = 4096;        // connections served at once; more wait for a thread
  std::size_t stack_bytes = 512u << 10;  // per thread (virtual; only touched pages cost memory)
  double idle_seconds = 30;              // a thread without work this long exits
};

class GrowingThreadPool : public httplib::TaskQueue {
 public:
  explicit GrowingThreadPool(ThreadPoolOptions options);
  ~GrowingThreadPool() override;
  GrowingThreadPool(const GrowingThreadPool&) = delete;
  GrowingThreadPool& operator=(const GrowingThreadPool&) = delete;

  void enqueue(std::function<void()> fn) override;
  void shutdown() override;  // runs what is queued, then waits for every thread to end

  struct Stats {
    std::size_t threads = 0;  // alive now
    std::size_t busy = 0;     // running a task
    std::size_t queued = 0;   // waiting for a thread (only at the cap)
    std::size_t peak_threads = 0;
  };
  Stats stats() const;

  struct State;  // shared with the threads, which may outlive a call to shutdown() by a moment

 private:
  std::shared_ptr<State> state_;
};

}  // namespace pdemesh::server
