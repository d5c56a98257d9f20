// Memory in whole pages; see Pages.h.
#include "etac/runtime/Pages.h"

#include <sys/mman.h>

#include <cstdint>

namespace etac::rt {

namespace {

size_t roundUp(size_t bytes) {
  return (bytes + kHugePageBytes - 1) / kHugePageBytes * kHugePageBytes;
}

}  // namespace

void *allocatePages(size_t bytes) {
  size_t size = roundUp(bytes ? bytes : 1);
  // One huge page more than needed, so that an aligned run of them fits;
  // the slack before and after it is unmapped again.
  void *m = mmap(nullptr, size + kHugePageBytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (m == MAP_FAILED) return nullptr;
  uintptr_t base = reinterpret_cast<uintptr_t>(m);
  uintptr_t at = (base + kHugePageBytes - 1) / kHugePageBytes * kHugePageBytes;
  if (at > base) munmap(m, at - base);
  size_t tail = base + size + kHugePageBytes - (at + size);
  if (tail) munmap(reinterpret_cast<void *>(at + size), tail);
#ifdef MADV_HUGEPAGE
  madvise(reinterpret_cast<void *>(at), size, MADV_HUGEPAGE);  // advice: failure only loses the gain
#endif
  return reinterpret_cast<void *>(at);
}

void freePages(void *p, size_t bytes) {
  if (p) munmap(p, roundUp(bytes ? bytes : 1));
}

}  // namespace etac::rt
