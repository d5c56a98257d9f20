#include "etac/runtime/ThreadPool.h"

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

namespace etac::rt {

namespace {

inline void cpuRelax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#elif defined(__aarch64__)
  asm volatile("yield");
#endif
}

// How long a worker spins for the next loop before it sleeps: a run's steps
// follow each other within microseconds; between runs it sleeps.
constexpr auto kSpin = std::chrono::microseconds(200);

// One thread's share of the current loop; thieves take from its front too.
struct alignas(64) Range {
  std::atomic<int> next{0};
  int end = 0;
};

// Set by a worker for its life and by a caller for its own share: a loop
// started from inside a task runs serially.
thread_local bool t_inLoop = false;

class Pool {
 public:
  int threads() const { return threads_; }

  void resize(int n) {
    n = n < 1 ? 1 : n;
    if (n == threads_) return;
    if (!workers_.empty()) {
      stop_.store(true);
      generation_.fetch_add(1);
      {
        std::lock_guard<std::mutex> lock(sleepMutex_);
        wake_.notify_all();
      }
      for (std::thread &t : workers_) t.join();
      workers_.clear();
      stop_.store(false);
    }
    ranges_.reset(new Range[n]);
    threads_ = n;
    // A worker starts at the current generation: the next loop is its first.
    const uint64_t seen = generation_.load();
    for (int k = 1; k < n; ++k) workers_.emplace_back([this, k, seen] { work(k, seen); });
  }

  int run(void *userContext, PoolTask task, int min, int size, uint8_t *closure) {
    if (size <= 0) return 0;
    if (threads_ == 1 || size == 1 || t_inLoop || !busy_.try_lock())
      return serial(userContext, task, min, size, closure);
    std::lock_guard<std::mutex> hold(busy_, std::adopt_lock);
    const int t = threads_;
    task_ = task;
    userContext_ = userContext;
    closure_ = closure;
    error_.store(0, std::memory_order_relaxed);
    for (int k = 0; k < t; ++k) {
      ranges_[k].next.store(min + static_cast<int>(int64_t(size) * k / t), std::memory_order_relaxed);
      ranges_[k].end = min + static_cast<int>(int64_t(size) * (k + 1) / t);
    }
    active_.store(t - 1, std::memory_order_relaxed);
    generation_.fetch_add(1);  // publishes the loop (seq_cst: see work())
    if (sleepers_.load() > 0) {
      std::lock_guard<std::mutex> lock(sleepMutex_);
      wake_.notify_all();
    }
    t_inLoop = true;
    drain(0);
    t_inLoop = false;
    while (active_.load(std::memory_order_acquire) != 0) cpuRelax();
    return error_.load(std::memory_order_relaxed);
  }

 private:
  static int serial(void *userContext, PoolTask task, int min, int size, uint8_t *closure) {
    for (int i = min; i < min + size; ++i)
      if (int e = task(userContext, i, closure)) return e;
    return 0;
  }

  // Thread k's range, then what is left of the others'.
  void drain(int k) {
    const int t = threads_;
    for (int j = 0; j < t; ++j) {
      Range &r = ranges_[(k + j) % t];
      for (;;) {
        if (error_.load(std::memory_order_relaxed)) return;
        int i = r.next.fetch_add(1, std::memory_order_relaxed);
        if (i >= r.end) break;
        if (int e = task_(userContext_, i, closure_)) {
          int none = 0;
          error_.compare_exchange_strong(none, e);
          return;
        }
      }
    }
  }

  void work(int k, uint64_t seen) {
    t_inLoop = true;
    for (;;) {
      uint64_t g;
      auto until = std::chrono::steady_clock::now() + kSpin;
      unsigned spins = 0;
      while ((g = generation_.load(std::memory_order_acquire)) == seen) {
        cpuRelax();
        if (++spins % 256 || std::chrono::steady_clock::now() < until) continue;
        // Sleep. The count and the generation are seq_cst on both sides:
        // run() either sees this sleeper and wakes it, or this thread sees
        // the new generation before it waits.
        std::unique_lock<std::mutex> lock(sleepMutex_);
        sleepers_.fetch_add(1);
        wake_.wait(lock, [&] { return generation_.load() != seen; });
        sleepers_.fetch_sub(1);
      }
      seen = g;
      if (stop_.load()) return;
      drain(k);
      active_.fetch_sub(1, std::memory_order_release);
    }
  }

  int threads_ = 1;
  std::unique_ptr<Range[]> ranges_{new Range[1]};
  std::vector<std::thread> workers_;
  // The current loop (written by run() before it publishes the generation).
  PoolTask task_ = nullptr;
  void *userContext_ = nullptr;
  uint8_t *closure_ = nullptr;
  std::atomic<int> error_{0};
  std::atomic<uint64_t> generation_{0};
  std::atomic<int> active_{0};  // workers not yet done with the current loop
  std::atomic<int> sleepers_{0};
  std::atomic<bool> stop_{false};
  std::mutex sleepMutex_;
  std::condition_variable wake_;
  std::mutex busy_;  // one loop at a time
};

// Never destroyed: its workers sleep through the process's exit, as Halide's
// did, rather than joining in a static destructor after the scratch pool
// their thread-local slabs return to may be gone.
Pool &pool() {
  static Pool *p = new Pool;
  return *p;
}

}  // namespace

int poolParallelFor(void *userContext, PoolTask task, int min, int size, uint8_t *closure) {
  return pool().run(userContext, task, min, size, closure);
}

void poolSetThreads(int n) {
  pool().resize(n);
}

int poolThreads() {
  return pool().threads();
}

}  // namespace etac::rt
