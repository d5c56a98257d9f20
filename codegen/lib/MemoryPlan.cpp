// Greedy-by-size offset assignment (the classic heuristic for static
// activation planning): big buffers first leave the small ones to fill gaps.
#include "etac/codegen/MemoryPlan.h"

#include <algorithm>
#include <numeric>
#include <utility>

namespace etac::codegen {

uint64_t alignUp(uint64_t n, uint64_t a) {
  return (n + a - 1) / a * a;
}

bool livesOverlap(const PlanBuffer &a, const PlanBuffer &b) {
  return a.first <= b.last && b.first <= a.last;
}

MemoryPlan planMemory(const std::vector<PlanBuffer> &buffers) {
  MemoryPlan plan;
  plan.offsets.assign(buffers.size(), 0);
  std::vector<size_t> order(buffers.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return buffers[a].bytes > buffers[b].bytes; });
  std::vector<size_t> placed;
  for (size_t i : order) {
    uint64_t size = alignUp(buffers[i].bytes);
    plan.sumBytes += size;
    // The byte ranges taken by placed buffers live at the same time, by offset.
    std::vector<std::pair<uint64_t, uint64_t>> taken;
    for (size_t j : placed)
      if (livesOverlap(buffers[i], buffers[j]))
        taken.push_back({plan.offsets[j], plan.offsets[j] + alignUp(buffers[j].bytes)});
    std::sort(taken.begin(), taken.end());
    uint64_t at = 0;  // first fit: the lowest gap big enough
    for (auto [lo, hi] : taken) {
      if (lo >= at + size) break;
      at = std::max(at, hi);
    }
    plan.offsets[i] = at;
    plan.arenaBytes = std::max(plan.arenaBytes, at + size);
    placed.push_back(i);
  }
  return plan;
}

}  // namespace etac::codegen
