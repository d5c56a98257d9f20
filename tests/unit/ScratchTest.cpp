// The kernels' per-thread scratch slabs (runtime/include/etac/runtime/Scratch.h).
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <thread>
#include <vector>

#include "etac/runtime/Scratch.h"

namespace {

using etac::rt::scratchAlloc;
using etac::rt::scratchFree;
using etac::rt::scratchStats;

bool aligned(void *p) {
  return reinterpret_cast<uintptr_t>(p) % 128 == 0;
}

// One "kernel": nested allocations, written whole, freed in `order`.
void kernel(const std::vector<size_t> &sizes, bool reverse) {
  std::vector<void *> ps;
  for (size_t i = 0; i < sizes.size(); ++i) {
    void *p = scratchAlloc(nullptr, sizes[i]);
    ASSERT_NE(p, nullptr);
    ASSERT_TRUE(aligned(p));
    std::memset(p, int(i + 1), sizes[i]);
    ps.push_back(p);
  }
  // Nothing overlaps: every block still holds its own byte.
  for (size_t i = 0; i < sizes.size(); ++i)
    for (size_t b = 0; b < sizes[i]; b += 997) ASSERT_EQ(static_cast<unsigned char *>(ps[i])[b], i + 1);
  if (reverse)
    for (size_t i = ps.size(); i-- > 0;) scratchFree(nullptr, ps[i]);
  else
    for (void *p : ps) scratchFree(nullptr, p);
}

TEST(Scratch, FirstRunFallsBackThenTheSlabServesEverything) {
  std::thread([] {
    std::vector<size_t> sizes = {100000, 17, 40000, 300000};
    kernel(sizes, true);
    size_t first = scratchStats().heapFallbacks;
    EXPECT_GT(first, 0u);
    EXPECT_GE(scratchStats().slabBytes, 100000u + 40000u + 300000u);
    for (int r = 0; r < 5; ++r) kernel(sizes, r % 2 == 0);  // out-of-order frees too
    EXPECT_EQ(scratchStats().heapFallbacks, first);
    kernel({10, 20, 30}, false);  // smaller requests fit
    EXPECT_EQ(scratchStats().heapFallbacks, first);
  }).join();
}

TEST(Scratch, AFreedBlockUnderALiveOneIsReusedOnlyOnceThatOneIsFreed) {
  std::thread([] {
    kernel({4096, 4096, 4096}, true);  // size the slab
    size_t before = scratchStats().heapFallbacks;
    void *a = scratchAlloc(nullptr, 4096);
    void *b = scratchAlloc(nullptr, 4096);
    scratchFree(nullptr, a);
    void *c = scratchAlloc(nullptr, 4096);  // above b: a's space is not live-safe yet
    EXPECT_NE(c, a);
    EXPECT_NE(c, b);
    scratchFree(nullptr, b);
    scratchFree(nullptr, c);
    void *d = scratchAlloc(nullptr, 4096);  // everything freed: back at the bottom
    EXPECT_EQ(d, a);
    scratchFree(nullptr, d);
    EXPECT_EQ(scratchStats().heapFallbacks, before);
  }).join();
}

TEST(Scratch, ThreadsHaveTheirOwnSlabs) {
  std::vector<std::thread> ts;
  std::vector<size_t> fallbacksAfterWarmup(4), fallbacksAtEnd(4);
  for (int t = 0; t < 4; ++t)
    ts.emplace_back([&, t] {
      std::vector<size_t> sizes = {size_t(50000 + 1000 * t), 70000};
      kernel(sizes, true);
      fallbacksAfterWarmup[t] = scratchStats().heapFallbacks;
      for (int r = 0; r < 50; ++r) kernel(sizes, true);
      fallbacksAtEnd[t] = scratchStats().heapFallbacks;
    });
  for (auto &t : ts) t.join();
  for (int t = 0; t < 4; ++t) EXPECT_EQ(fallbacksAtEnd[t], fallbacksAfterWarmup[t]) << "thread " << t;
}

// What a Model does at construction: after attaching with a need, new
// threads (kernel workers, callers) get slabs that already fit it, so even
// their first allocations never reach the heap.
TEST(Scratch, AttachSizesTheSlabsBeforeTheFirstUse) {
  const size_t need = 3 * 1024 * 1024;
  etac::rt::scratchAttach(need, 3);
  EXPECT_GE(scratchStats().slabs, 4u);  // 3 threads + 1 model
  std::vector<std::thread> ts;
  std::vector<size_t> fallbacks(3, 1), capacity(3, 0);
  for (int t = 0; t < 3; ++t)
    ts.emplace_back([&, t] {
      scratchFree(nullptr, scratchAlloc(nullptr, 1));  // takes the thread's slab (stats are per slab)
      size_t before = scratchStats().heapFallbacks;
      kernel({need / 2 - 4096, need / 4, need / 8}, true);
      fallbacks[t] = scratchStats().heapFallbacks - before;
      capacity[t] = scratchStats().slabBytes;
    });
  for (auto &t : ts) t.join();
  for (int t = 0; t < 3; ++t) {
    EXPECT_EQ(fallbacks[t], 0u) << "thread " << t;
    EXPECT_GE(capacity[t], need) << "thread " << t;
  }
  etac::rt::scratchDetach();
}

TEST(Scratch, ZeroBytesAndNull) {
  void *p = scratchAlloc(nullptr, 0);
  EXPECT_NE(p, nullptr);
  scratchFree(nullptr, p);
  scratchFree(nullptr, nullptr);
}

}  // namespace
