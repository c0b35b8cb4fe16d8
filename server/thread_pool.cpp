#include "server/thread_pool.h"

#include <pthread.h>

#include <chrono>
#include <condition_variable>
#include <deque>
#include <mutex>

#include "server/util.h"

namespace pdemesh::server {

struct GrowingThreadPool::State {
  ThreadPoolOptions options;
  mutable std::mutex mutex;
  std::condition_variable work;  // a task was queued, or shutdown
  std::condition_variable gone;  // a thread ended
  std::deque<std::function<void()>> queue;
  std::size_t threads = 0;
  std::size_t idle = 0;
  std::size_t peak = 0;
  bool stopping = false;
  bool warned_at_cap = false;
};

namespace {

using State = GrowingThreadPool::State;

void run_worker(const std::shared_ptr<State>& s) {
  std::unique_lock lock(s->mutex);
  for (;;) {
    if (s->queue.empty()) {
      if (s->stopping) break;
      ++s->idle;
      const bool woke = s->work.wait_for(lock, std::chrono::duration<double>(s->options.idle_seconds),
                                         [&] { return s->stopping || !s->queue.empty(); });
      --s->idle;
      if (!woke) break;  // idle too long: the pool shrinks back
      continue;
    }
    std::function<void()> fn = std::move(s->queue.front());
    s->queue.pop_front();
    lock.unlock();
    fn();
    fn = nullptr;  // the task's captures go before the lock is taken again
    lock.lock();
  }
  --s->threads;
  s->gone.notify_all();
}

extern "C" void* thread_main(void* arg) {
  auto* s = static_cast<std::shared_ptr<State>*>(arg);
  run_worker(*s);
  delete s;
  return nullptr;
}

}  // namespace

GrowingThreadPool::GrowingThreadPool(ThreadPoolOptions options) : state_(std::make_shared<State>()) {
  state_->options = options;
}

GrowingThreadPool::~GrowingThreadPool() { shutdown(); }

void GrowingThreadPool::enqueue(std::function<void()> fn) {
  std::unique_lock lock(state_->mutex);
  state_->queue.push_back(std::move(fn));
  // Idle threads not yet woken by earlier tasks are counted against the queue, so a burst of
  // connections starts as many threads as it needs.
  if (state_->idle >= state_->queue.size()) {
    state_->work.notify_one();
    return;
  }
  if (state_->threads >= state_->options.max_threads) {
    if (!state_->warned_at_cap) {
      state_->warned_at_cap = true;
      log_line("server",
               "\"event\":\"connection_threads_at_cap\",\"threads\":" + std::to_string(state_->threads));
    }
    return;  // taken by the next thread that is done
  }
  pthread_attr_t attr;
  pthread_attr_init(&attr);
  pthread_attr_setstacksize(&attr, state_->options.stack_bytes);
  pthread_attr_setdetachstate(&attr, PTHREAD_CREATE_DETACHED);
  auto* arg = new std::shared_ptr<State>(state_);
  pthread_t tid;
  if (pthread_create(&tid, &attr, thread_main, arg) == 0) {
    ++state_->threads;
    if (state_->threads > state_->peak) state_->peak = state_->threads;
  } else {
    delete arg;  // no thread now (out of memory or threads): an existing one takes the task later
    if (state_->threads == 0) {
      auto task = std::move(state_->queue.back());
      state_->queue.pop_back();
      lock.unlock();
      task();  // never lose a connection: run it here
    }
  }
  pthread_attr_destroy(&attr);
}

void GrowingThreadPool::shutdown() {
  std::unique_lock lock(state_->mutex);
  state_->stopping = true;
  state_->work.notify_all();
  state_->gone.wait(lock, [&] { return state_->threads == 0; });
}

GrowingThreadPool::Stats GrowingThreadPool::stats() const {
  std::lock_guard lock(state_->mutex);
  Stats st;
  st.threads = state_->threads;
  st.busy = state_->threads - state_->idle;
  st.queued = state_->queue.size();
  st.peak_threads = state_->peak;
  return st;
}

}  // namespace pdemesh::server
