// The memory plan: live values never share bytes, offsets are aligned, and
// reuse makes the arena no larger than all intermediates side by side.
#include <gtest/gtest.h>

#include <random>

#include "etac/codegen/MemoryPlan.h"

using namespace etac::codegen;

namespace {

void expectValid(const std::vector<PlanBuffer> &bufs, const MemoryPlan &plan) {
  ASSERT_EQ(plan.offsets.size(), bufs.size());
  uint64_t sum = 0;
  for (size_t i = 0; i < bufs.size(); ++i) {
    sum += alignUp(bufs[i].bytes);
    EXPECT_EQ(plan.offsets[i] % kAlignment, 0u);
    EXPECT_LE(plan.offsets[i] + bufs[i].bytes, plan.arenaBytes);
    for (size_t j = i + 1; j < bufs.size(); ++j) {
      if (!livesOverlap(bufs[i], bufs[j]) || !bufs[i].bytes || !bufs[j].bytes) continue;
      bool disjoint = plan.offsets[i] + bufs[i].bytes <= plan.offsets[j] ||
                      plan.offsets[j] + bufs[j].bytes <= plan.offsets[i];
      EXPECT_TRUE(disjoint) << "buffers " << i << " and " << j << " are live together and share bytes";
    }
  }
  EXPECT_EQ(plan.sumBytes, sum);
  EXPECT_LE(plan.arenaBytes, plan.sumBytes);
}

}  // namespace

TEST(MemoryPlan, ChainReusesMemory) {
  // a -> b -> c -> d: each value dies when the next but one is written.
  std::vector<PlanBuffer> bufs = {{1000, 0, 1}, {1000, 1, 2}, {1000, 2, 3}, {1000, 3, 4}};
  MemoryPlan plan = planMemory(bufs);
  expectValid(bufs, plan);
  EXPECT_EQ(plan.arenaBytes, 2 * alignUp(1000));
  EXPECT_EQ(plan.offsets[0], plan.offsets[2]);
}

TEST(MemoryPlan, AllLiveNeedsTheSum) {
  std::vector<PlanBuffer> bufs = {{10, 0, 5}, {100, 1, 5}, {64, 2, 5}};
  MemoryPlan plan = planMemory(bufs);
  expectValid(bufs, plan);
  EXPECT_EQ(plan.arenaBytes, plan.sumBytes);
}

TEST(MemoryPlan, SmallFillsAGap) {
  // Two big values live together; a small one, live after the first dies, goes into its place.
  std::vector<PlanBuffer> bufs = {{4096, 0, 1}, {4096, 0, 3}, {100, 2, 3}};
  MemoryPlan plan = planMemory(bufs);
  expectValid(bufs, plan);
  EXPECT_EQ(plan.arenaBytes, 2 * 4096u);
}

TEST(MemoryPlan, RandomLifetimes) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<PlanBuffer> bufs;
    for (int i = 0; i < 60; ++i) {
      int first = int(rng() % 40);
      bufs.push_back({rng() % 5000, first, first + int(rng() % 10)});
    }
    expectValid(bufs, planMemory(bufs));
  }
}

TEST(MemoryPlan, Empty) {
  MemoryPlan plan = planMemory({});
  EXPECT_EQ(plan.arenaBytes, 0u);
}
