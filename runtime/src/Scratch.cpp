// The pool of per-thread stack slabs for the kernels' temporaries; see Scratch.h.
#include "etac/runtime/Scratch.h"

#include <pthread.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <mutex>
#include <thread>

namespace etac::rt {

namespace {

constexpr size_t kNone = SIZE_MAX;
// Halide's pool has at most 256 threads; the rest is for the callers.
constexpr int kMaxSlabs = 1024;

// In front of every block, slab or heap, so the data stays aligned.
struct alignas(kScratchAlign) Header {
  size_t prev;   // slab offset of the block below this one, kNone if none
  size_t bytes;  // of the block, header included
  bool heap;     // served by the heap (did not fit)
  bool freed;    // freed, but a block above it is still live
};
static_assert(sizeof(Header) == kScratchAlign);

void *heapBlock(size_t need) {
  void *p = std::aligned_alloc(kScratchAlign, need);
  if (!p) return nullptr;
  *static_cast<Header *>(p) = {kNone, need, true, false};
  return static_cast<char *>(p) + sizeof(Header);
}

void spinAcquire(std::atomic<bool> &flag) {
  bool expected = false;
  while (!flag.compare_exchange_weak(expected, true, std::memory_order_acquire)) {
    expected = false;
    std::this_thread::yield();
  }
}

// A cache-line pair of its own: each thread writes its slab's header on
// every allocation, and slabs that shared a line made every lock cmpxchg on
// `busy` a cross-core miss (3 % of bench's run in scratchAlloc/Free).
struct alignas(128) Slab {
  char *base = nullptr;
  size_t capacity = 0, top = 0, last = kNone;
  size_t heapLive = 0;  // bytes of the live blocks the heap served
  size_t wanted = 0;    // the deepest the slab would have had to be
  size_t fallbacks = 0;
  // The size scratchAttach wanted while the slab was busy: the owner
  // regrows to it when the slab is next empty.
  std::atomic<size_t> reserved{0};
  // A thread owns the slab (its t_slab points here).
  std::atomic<bool> taken{false};
  // Blocks are live; held by the owner from its outermost allocation to the
  // last free, and by scratchAttach while it regrows the slab.
  std::atomic<bool> busy{false};

  bool empty() const { return top == 0 && heapLive == 0; }
  Header *at(size_t offset) const { return reinterpret_cast<Header *>(base + offset); }

  void *alloc(size_t bytes) {
    if (empty()) spinAcquire(busy);
    size_t need = scratchBlockBytes(bytes);
    if (top + need > capacity) {
      heapLive += need;
      wanted = std::max(wanted, top + heapLive);
      ++fallbacks;
      return heapBlock(need);
    }
    Header *h = at(top);
    *h = {last, need, false, false};
    last = top;
    top += need;
    return reinterpret_cast<char *>(h) + sizeof(Header);
  }

  void free(void *ptr) {
    Header *h = reinterpret_cast<Header *>(static_cast<char *>(ptr) - sizeof(Header));
    if (h->heap) {
      heapLive -= h->bytes;
      std::free(h);
    } else {
      h->freed = true;
      while (last != kNone && at(last)->freed) {
        top = last;
        last = at(last)->prev;
      }
    }
    if (!empty()) return;
    size_t target = std::max(wanted, reserved.load(std::memory_order_relaxed));
    if (target > capacity) grow(target);
    wanted = 0;
    busy.store(false, std::memory_order_release);
  }

  // Only while empty and held (busy), so no live block moves. Rounded up
  // with a quarter to spare, so a slowly growing depth regrows rarely.
  void grow(size_t bytes) {
    size_t cap = (bytes + (bytes >> 2) + 65535) / 65536 * 65536;
    char *p = static_cast<char *>(std::aligned_alloc(kScratchAlign, cap));
    if (!p) return;  // keep the old slab; requests keep falling back
    std::free(base);
    base = p;
    capacity = cap;
  }
};

// Constant-initialized (every member is), so a Model constructed during
// another file's static initialization finds it ready. Never destroyed
// member by member: the slabs live as long as the process.
struct Pool {
  std::mutex mutex;  // attach, detach and adding slabs
  Slab slabs[kMaxSlabs];
  std::atomic<int> count{0};
  size_t bytes = 0;  // the largest per-thread need attached so far
  int models = 0, threads = 0;
};
Pool g_pool;
thread_local Slab *t_slab = nullptr;

// A thread's slab goes back to the pool when the thread ends.
void release(void *slab) {
  static_cast<Slab *>(slab)->taken.store(false, std::memory_order_release);
}
pthread_key_t slabKey() {
  static pthread_key_t key = [] {
    pthread_key_t k;
    pthread_key_create(&k, release);
    return k;
  }();
  return key;
}

Slab *own(Slab *s) {
  t_slab = s;
  pthread_setspecific(slabKey(), s);
  return s;
}

// The calling thread's slab: a free one of the pool, else a new empty one;
// nullptr if the pool is full (then the heap serves the thread).
Slab *mine() {
  if (t_slab) return t_slab;
  Pool &p = g_pool;
  int n = p.count.load(std::memory_order_acquire);
  for (int i = 0; i < n; ++i) {
    bool expected = false;
    if (p.slabs[i].taken.compare_exchange_strong(expected, true, std::memory_order_acq_rel))
      return own(&p.slabs[i]);
  }
  std::lock_guard<std::mutex> lock(p.mutex);
  int i = p.count.load(std::memory_order_relaxed);
  if (i == kMaxSlabs) return nullptr;
  p.slabs[i].taken.store(true, std::memory_order_relaxed);
  p.count.store(i + 1, std::memory_order_release);
  return own(&p.slabs[i]);
}

// Under the pool's mutex: threads + models slabs, each at least p.bytes.
void reserveLocked(Pool &p) {
  int want = std::min(kMaxSlabs, p.threads + p.models);
  while (p.count.load(std::memory_order_relaxed) < want) {
    Slab &s = p.slabs[p.count.load(std::memory_order_relaxed)];
    if (p.bytes) s.grow(p.bytes);
    p.count.fetch_add(1, std::memory_order_release);
  }
  for (int i = 0; i < p.count.load(std::memory_order_relaxed); ++i) {
    Slab &s = p.slabs[i];
    if (s.capacity >= p.bytes) continue;
    if (&s == t_slab) {  // the caller's own, between its runs
      if (s.empty()) s.grow(p.bytes);
      continue;
    }
    // Regrown now if no kernel is using it (a worker between runs), else by
    // its owner when it is next empty: waiting here could deadlock with a
    // kernel whose new worker waits for the mutex.
    bool expected = false;
    if (s.busy.compare_exchange_strong(expected, true, std::memory_order_acquire)) {
      s.grow(p.bytes);
      s.busy.store(false, std::memory_order_release);
    } else {
      s.reserved.store(p.bytes, std::memory_order_relaxed);
    }
  }
}

}  // namespace

void *scratchAlloc(void *, size_t bytes) {
  Slab *s = mine();
  return s ? s->alloc(bytes) : heapBlock(scratchBlockBytes(bytes));
}

void scratchFree(void *, void *ptr) {
  if (!ptr) return;
  if (t_slab) {
    t_slab->free(ptr);
    return;
  }
  std::free(static_cast<char *>(ptr) - sizeof(Header));  // a thread beyond the pool
}

void scratchAttach(size_t bytesPerThread, int kernelThreads) {
  Pool &p = g_pool;
  slabKey();
  std::lock_guard<std::mutex> lock(p.mutex);
  ++p.models;
  p.bytes = std::max(p.bytes, bytesPerThread);
  p.threads = std::max(p.threads, kernelThreads);
  reserveLocked(p);
}

void scratchDetach() {
  std::lock_guard<std::mutex> lock(g_pool.mutex);
  if (g_pool.models > 0) --g_pool.models;
}

void scratchThreads(int kernelThreads) {
  std::lock_guard<std::mutex> lock(g_pool.mutex);
  g_pool.threads = std::max(g_pool.threads, kernelThreads);
  reserveLocked(g_pool);
}

int defaultKernelThreads() {
  for (const char *name : {"HL_NUM_THREADS", "HL_NUMTHREADS"})
    if (const char *v = std::getenv(name)) {
      int n = std::atoi(v);
      if (n > 0) return std::min(n, 256);
    }
  return std::max(1u, std::thread::hardware_concurrency());
}

ScratchStats scratchStats() {
  Slab *s = t_slab;
  return {s ? s->capacity : 0, s ? s->fallbacks : 0, size_t(g_pool.count.load())};
}

}  // namespace etac::rt
