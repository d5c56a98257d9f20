// Per-thread stack slabs for the kernels' temporaries; see Scratch.h.
#include "etac/runtime/Scratch.h"

#include <algorithm>
#include <cstdint>
#include <cstdlib>

namespace etac::rt {

namespace {

// Halide wants its buffers aligned for the widest vector loads; 128 bytes
// is what its own allocator gives.
constexpr size_t kAlign = 128;
constexpr size_t kNone = SIZE_MAX;

// In front of every block, slab or heap; kAlign bytes so the data stays aligned.
struct alignas(kAlign) Header {
  size_t prev;   // slab offset of the block below this one, kNone if none
  size_t bytes;  // of the block, header included
  bool heap;     // served by the heap (did not fit)
  bool freed;    // freed, but a block above it is still live
};
static_assert(sizeof(Header) == kAlign);

struct Slab {
  char *base = nullptr;
  size_t capacity = 0, top = 0, last = kNone;
  size_t heapLive = 0;  // bytes of the live blocks the heap served
  size_t wanted = 0;    // the deepest the slab would have had to be
  size_t fallbacks = 0;

  ~Slab() { std::free(base); }

  Header *at(size_t offset) const { return reinterpret_cast<Header *>(base + offset); }

  void *alloc(size_t bytes) {
    size_t need = sizeof(Header) + (bytes + kAlign - 1) / kAlign * kAlign;
    if (top + need > capacity) {
      heapLive += need;
      wanted = std::max(wanted, top + heapLive);
      ++fallbacks;
      void *p = std::aligned_alloc(kAlign, need);
      if (!p) return nullptr;
      *static_cast<Header *>(p) = {kNone, need, true, false};
      return static_cast<char *>(p) + sizeof(Header);
    }
    Header *h = at(top);
    *h = {last, need, false, false};
    last = top;
    top += need;
    return reinterpret_cast<char *>(h) + sizeof(Header);
  }

  void free(void *ptr) {
    Header *h = reinterpret_cast<Header *>(static_cast<char *>(ptr) - sizeof(Header));
    if (h->heap) {
      heapLive -= h->bytes;
      std::free(h);
    } else {
      h->freed = true;
      while (last != kNone && at(last)->freed) {
        top = last;
        last = at(last)->prev;
      }
    }
    if (top == 0 && heapLive == 0 && wanted > capacity) regrow();
  }

  // Only when empty, so no live block moves.
  void regrow() {
    size_t cap = (wanted + (wanted >> 2) + 65535) / 65536 * 65536;
    char *p = static_cast<char *>(std::aligned_alloc(kAlign, cap));
    if (!p) return;  // keep the old slab; requests keep falling back
    std::free(base);
    base = p;
    capacity = cap;
    wanted = 0;
  }
};

thread_local Slab t_slab;

}  // namespace

void *scratchAlloc(void *, size_t bytes) {
  return t_slab.alloc(bytes);
}

void scratchFree(void *, void *ptr) {
  if (ptr) t_slab.free(ptr);
}

ScratchStats scratchStats() {
  return {t_slab.capacity, t_slab.fallbacks};
}

}  // namespace etac::rt
