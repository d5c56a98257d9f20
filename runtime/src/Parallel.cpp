#include "etac/runtime/Parallel.h"

#include <atomic>

namespace etac::rt {

namespace {
void serial(int tasks, ParallelTask task, void *closure) {
  for (int i = 0; i < tasks; ++i) task(closure, i);
}
std::atomic<ParallelFor> current{serial};
}  // namespace

void setParallelFor(ParallelFor impl) {
  current.store(impl ? impl : serial);
}

void parallelFor(int tasks, ParallelTask task, void *closure) {
  current.load()(tasks, task, closure);
}

}  // namespace etac::rt
