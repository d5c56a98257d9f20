// The kernels' temporary memory, without the heap in steady state.
//
// A Halide kernel keeps small intermediates on the stack, but one above
// 16 KB (an attention tile, a matmul panel) goes through halide_malloc, and
// inside a parallel loop that is once per task: thousands of malloc/free
// pairs per inference. Generated libraries install these two functions as
// Halide's allocator (halide_set_custom_malloc/free). Each thread gets one
// slab used as a stack: Halide's allocations are nested scopes, freed in
// reverse order on the thread that made them (a worker that runs another
// task while it waits finishes that task first). A request that does not
// fit is served by the heap once and remembered; when the slab is empty it
// is regrown to the largest depth seen. So the first run on a thread may
// allocate and every later run reuses the slabs: zero heap calls.
#pragma once

#include <cstddef>

namespace etac::rt {

// halide_malloc_t / halide_free_t (the context argument is unused).
void *scratchAlloc(void *context, size_t bytes);
void scratchFree(void *context, void *ptr);

// The calling thread's slab: its capacity, and the requests the heap served
// because they did not fit (cumulative).
struct ScratchStats {
  size_t slabBytes = 0;
  size_t heapFallbacks = 0;
};
ScratchStats scratchStats();

}  // namespace etac::rt
