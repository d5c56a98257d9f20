// The parallel loop the runtime's own steps (ILSA scoring) run their tasks
// on: a generated library installs its kernels' thread pool (ThreadPool.h,
// through halide_do_par_for) at construction. Until one is installed, the
// tasks run in order on the caller.
//
// Callers split their work into a fixed number of tasks, independent of the
// thread count, and combine the tasks' partial results in task order: the
// numbers do not depend on how many threads there are.
#pragma once

namespace etac::rt {

using ParallelTask = void (*)(void *closure, int task);
using ParallelFor = void (*)(int tasks, ParallelTask task, void *closure);

// Process-wide; idempotent. nullptr restores the serial loop.
void setParallelFor(ParallelFor impl);

// Runs task(closure, i) for i in [0, tasks), possibly at the same time.
void parallelFor(int tasks, ParallelTask task, void *closure);

// Runs f(i) for i in [0, tasks) through parallelFor (f must outlive the call).
template <typename F>
void parallelFor(int tasks, F &f) {
  parallelFor(
      tasks, [](void *c, int i) { (*static_cast<F *>(c))(i); }, &f);
}

}  // namespace etac::rt
