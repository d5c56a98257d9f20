// How much heap a compiled kernel asks Halide's allocator for at once.
//
// A kernel's temporaries above Halide's stack limit go through halide_malloc,
// which the generated library routes to per-thread scratch slabs
// (runtime/include/etac/runtime/Scratch.h). For run() never to touch the
// heap, the slabs must be sized before the first run, for the largest input
// the library accepts. This bounds it from the lowered Halide IR: the sizes
// of the heap Allocate nodes, as intervals over the maximum buffer extents,
// summed along the deepest nesting.
#pragma once

#include <Halide.h>

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace etac::codegen {

// Records the lowered body of `pipeline` when it is next compiled, before
// Halide moves its parallel loops into closures (whose variables bounds
// cannot follow). The pipeline owns the pass; `out` must outlive the compile.
void captureLoweredBody(Halide::Pipeline &pipeline, Halide::Internal::Stmt *out);

// The peak bytes of live heap allocations of one call of a kernel whose
// lowered body is `body`, as the runtime's slab counts them (each block
// rounded up and given its header). `argNames[i]` and `extents[i]` are
// argument i's name and the [smallest, largest] legal extent of each of its
// dims, Halide dim order (innermost first); the argument mins are 0.
// nullopt: some allocation has no bound.
std::optional<uint64_t> peakScratchBytes(
    const Halide::Internal::Stmt &body, const std::vector<std::string> &argNames,
    const std::vector<std::vector<std::pair<int64_t, int64_t>>> &extents);

}  // namespace etac::codegen
