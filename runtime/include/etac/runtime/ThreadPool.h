// The kernels' thread pool: a generated library installs poolParallelFor as
// Halide's do_par_for (halide_set_custom_do_par_for), so every parallel loop
// of its kernels, and the runtime's own (Parallel.h), runs here.
//
// A loop of n iterations on T threads (the caller and T - 1 workers) gives
// thread k the k-th contiguous range of n / T iterations first. Consecutive
// steps over the same rows (a norm, the product after it, its residual add)
// then run each row on the same core, whose caches hold what that core wrote
// in the step before; Halide's own pool hands iterations to whichever thread
// asks next, so about half of every step's input came from the other core.
// On the bench model (Zen 5, 2 threads) the dense run went from 372.5-375.0
// to 358.5-360.1 ms: the ViT's attention 10 % faster, its out-proj 9 %, the
// patch Conv 7 %, the LLM's o_proj 4.5 %. A thread whose
// range is done takes the rest of the others', front first: iterations of
// unequal cost (a causal attention's query tiles) still balance.
//
// Workers spin for a while after a loop (the next step starts within
// microseconds), then sleep until the next one. A loop started while another
// caller's loop runs, or from inside a task, runs on its caller alone.
#pragma once

#include <cstdint>

namespace etac::rt {

// halide_task_t and halide_do_par_for_t, without Halide's headers.
using PoolTask = int (*)(void *userContext, int iteration, uint8_t *closure);

// Runs task(userContext, i, closure) for i in [min, min + size); returns the
// first non-zero result of a task (after which no new iteration starts), or 0.
int poolParallelFor(void *userContext, PoolTask task, int min, int size, uint8_t *closure);

// Sets the thread count (the caller and n - 1 workers; n < 1 means 1),
// starting or joining workers here: a thread's creation allocates, a loop
// does not. Must not be called while a loop runs.
void poolSetThreads(int n);
int poolThreads();

}  // namespace etac::rt
