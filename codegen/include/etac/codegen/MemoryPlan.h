// The compile-time memory plan: every intermediate value of the lowered
// program gets an offset in one arena. Two values may share bytes only if
// their lifetimes (first step defining them .. last step reading them,
// inclusive) do not overlap. Sizes are each value's size at the declared
// maximum of the dynamic dims, so any run within the maxima fits.
#pragma once

#include <cstdint>
#include <vector>

namespace etac::codegen {

constexpr uint64_t kAlignment = 64;  // cache line and AVX-512 vector

struct PlanBuffer {
  uint64_t bytes = 0;
  int first = 0;  // step that writes it
  int last = 0;   // last step that reads it (>= first)
};

struct MemoryPlan {
  std::vector<uint64_t> offsets;  // per buffer, multiples of kAlignment
  uint64_t arenaBytes = 0;
  uint64_t sumBytes = 0;  // sum of all buffers' (aligned) sizes: the arena without reuse
};

// Greedy by size: the largest buffers are placed first, each at the lowest
// aligned offset that does not collide with an already placed buffer whose
// lifetime overlaps its own.
MemoryPlan planMemory(const std::vector<PlanBuffer> &buffers);

// Whether two buffers' lifetimes overlap (then they must not share bytes).
bool livesOverlap(const PlanBuffer &a, const PlanBuffer &b);

uint64_t alignUp(uint64_t n, uint64_t a = kAlignment);

}  // namespace etac::codegen
