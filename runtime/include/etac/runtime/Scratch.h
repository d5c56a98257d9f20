// The kernels' temporary memory, sized before the first run.
//
// A Halide kernel keeps small intermediates on the stack, but one above
// 16 KB (an attention tile, a matmul panel) goes through halide_malloc, and
// inside a parallel loop that is once per task: thousands of malloc/free
// pairs per inference. Generated libraries install scratchAlloc/scratchFree
// as Halide's allocator (halide_set_custom_malloc/free). Each thread that
// runs kernels takes one slab from a process-wide pool and uses it as a
// stack: Halide's allocations are nested scopes, freed in reverse order on
// the thread that made them (a worker that runs another task while it waits
// finishes that task first).
//
// The compiler bounds, from the lowered kernels, the most scratch one thread
// needs at the compiled maximum dims (codegen/lib/ScratchBound.h). A Model
// attaches at construction with that bound: the pool then holds one slab of
// that size per kernel thread plus one per live Model (its caller), all
// allocated there and then. So run() takes slabs and never the heap. If a
// request does not fit after all (a bound that was wrong, a thread beyond
// the pool), the heap serves it once and is counted (ScratchStats); the slab
// is regrown to the depth seen when it is next empty.
#pragma once

#include <cstddef>

namespace etac::rt {

// Every block is aligned for the widest vector loads (128 bytes, what
// Halide's own allocator gives) and has a header of that size in front.
constexpr size_t kScratchAlign = 128;
// The slab bytes a request of `bytes` takes.
constexpr size_t scratchBlockBytes(size_t bytes) {
  return kScratchAlign + (bytes + kScratchAlign - 1) / kScratchAlign * kScratchAlign;
}

// halide_malloc_t / halide_free_t (the context argument is unused).
void *scratchAlloc(void *context, size_t bytes);
void scratchFree(void *context, void *ptr);

// A Model's lifetime: attach at construction with the scratch one thread
// needs (bytes); the pool grows to threads + live Models slabs, each at
// least the largest size attached so far. Detach at destruction (slabs
// stay for the next Model). kernelThreads: the kernels' thread pool size.
void scratchAttach(size_t bytesPerThread, int kernelThreads);
void scratchDetach();
// The kernels' thread pool was resized: enough slabs for it.
void scratchThreads(int kernelThreads);

// The thread count the kernels' pool starts with: HL_NUM_THREADS, else the
// hardware threads.
int defaultKernelThreads();

// The calling thread's slab: its capacity, and the requests the heap served
// because they did not fit (cumulative, all threads).
struct ScratchStats {
  size_t slabBytes = 0;
  size_t heapFallbacks = 0;
  size_t slabs = 0;  // slabs in the pool
};
ScratchStats scratchStats();

}  // namespace etac::rt
