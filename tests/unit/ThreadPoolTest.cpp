// The kernels' thread pool (runtime/include/etac/runtime/ThreadPool.h).
#include <dirent.h>
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

#include "etac/runtime/ThreadPool.h"

namespace {

using etac::rt::poolParallelFor;
using etac::rt::poolSetThreads;
using etac::rt::poolThreads;

// Counts of the iterations run, offset by the loop's min.
struct Counts {
  int min = 0;
  std::vector<std::atomic<int>> n;
  Counts(int min, int size) : min(min), n(size) {}
  static int task(void *, int i, uint8_t *c) {
    Counts *self = reinterpret_cast<Counts *>(c);
    self->n.at(i - self->min).fetch_add(1);
    return 0;
  }
};

int threadsOfProcess() {
  int n = 0;
  if (DIR *d = opendir("/proc/self/task")) {
    while (dirent *e = readdir(d))
      if (e->d_name[0] != '.') ++n;
    closedir(d);
  }
  return n;
}

// The thread count once it reaches `want`, or after 1 s: a joined thread can
// stay listed in /proc/self/task for a moment after pthread_join returns.
int threadsSettledAt(int want) {
  int n = threadsOfProcess();
  for (int i = 0; i < 1000 && n != want; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
    n = threadsOfProcess();
  }
  return n;
}

TEST(ThreadPool, EveryIterationRunsOnceAtAnyThreadCount) {
  for (int threads : {1, 2, 3, 5}) {
    poolSetThreads(threads);
    EXPECT_EQ(poolThreads(), threads);
    for (int min : {0, -5, 17})
      for (int size : {0, 1, 2, 3, 7, 100, 1001}) {
        Counts c(min, size);
        ASSERT_EQ(poolParallelFor(nullptr, Counts::task, min, size, reinterpret_cast<uint8_t *>(&c)), 0);
        for (int i = 0; i < size; ++i)
          ASSERT_EQ(c.n[i].load(), 1)
              << "iteration " << min + i << " of " << size << " on " << threads << " threads";
      }
  }
  poolSetThreads(2);
}

// Iteration 0 fails: its code is the loop's, and the threads claim no new
// iteration after it (the rest of the loop is not run).
TEST(ThreadPool, TheFirstErrorIsReturnedAndEndsTheLoop) {
  for (int threads : {1, 2, 4}) {
    poolSetThreads(threads);
    std::atomic<int> ran{0};
    auto task = [](void *, int i, uint8_t *c) {
      reinterpret_cast<std::atomic<int> *>(c)->fetch_add(1);
      return i == 0 ? 42 : 0;
    };
    EXPECT_EQ(poolParallelFor(nullptr, task, 0, 1000, reinterpret_cast<uint8_t *>(&ran)), 42);
    EXPECT_LT(ran.load(), 1000) << threads << " threads";
  }
  poolSetThreads(2);
}

// A loop started inside a task runs on that task's thread, whole.
TEST(ThreadPool, ANestedLoopRunsOnItsCaller) {
  poolSetThreads(2);
  struct Outer {
    std::mutex m;
    std::vector<bool> sameThread;
    std::atomic<int> inner{0};
  } o;
  auto outer = [](void *, int, uint8_t *c) {
    Outer *o = reinterpret_cast<Outer *>(c);
    struct Inner {
      Outer *o;
      std::thread::id caller;
      bool same = true;
    } in{o, std::this_thread::get_id()};
    auto inner = [](void *, int, uint8_t *c) {
      Inner *in = reinterpret_cast<Inner *>(c);
      in->same = in->same && std::this_thread::get_id() == in->caller;
      in->o->inner.fetch_add(1);
      return 0;
    };
    int e = poolParallelFor(nullptr, inner, 0, 16, reinterpret_cast<uint8_t *>(&in));
    std::lock_guard<std::mutex> lock(o->m);
    o->sameThread.push_back(in.same);
    return e;
  };
  ASSERT_EQ(poolParallelFor(nullptr, outer, 0, 8, reinterpret_cast<uint8_t *>(&o)), 0);
  EXPECT_EQ(o.inner.load(), 8 * 16);
  ASSERT_EQ(o.sameThread.size(), 8u);
  for (bool same : o.sameThread) EXPECT_TRUE(same);
}

// Two callers at once: one has the pool, the other runs its loop itself.
TEST(ThreadPool, ConcurrentCallersBothComplete) {
  poolSetThreads(3);
  auto caller = [](int *bad) {
    for (int r = 0; r < 200; ++r) {
      Counts c(0, 64);
      poolParallelFor(nullptr, Counts::task, 0, 64, reinterpret_cast<uint8_t *>(&c));
      for (auto &n : c.n) *bad += n.load() != 1;
    }
  };
  int bad1 = 0, bad2 = 0;
  std::thread a(caller, &bad1), b(caller, &bad2);
  a.join();
  b.join();
  EXPECT_EQ(bad1, 0);
  EXPECT_EQ(bad2, 0);
  poolSetThreads(2);
}

// n threads are the caller and n - 1 workers, started and joined by the
// resize, not by a loop.
TEST(ThreadPool, ResizingStartsAndJoinsTheWorkers) {
  poolSetThreads(1);
  const int base = threadsOfProcess();
  poolSetThreads(4);
  EXPECT_EQ(threadsOfProcess(), base + 3);
  Counts c(0, 100);
  poolParallelFor(nullptr, Counts::task, 0, 100, reinterpret_cast<uint8_t *>(&c));
  EXPECT_EQ(threadsOfProcess(), base + 3);
  poolSetThreads(2);
  EXPECT_EQ(threadsSettledAt(base + 1), base + 1);
  poolSetThreads(1);
  EXPECT_EQ(threadsSettledAt(base), base);
  poolSetThreads(2);
}

}  // namespace
