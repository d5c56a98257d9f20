// Memory in whole pages for a Model's weights and arena.
//
// The matrix products stream weight panels through a physically indexed L2
// cache. With 4 KiB pages the physical placement of a panel is a lottery:
// mapped straight from weights.bin, bench's dense run took 420 ms with the
// file's pages as one boot left them in the page cache and 403 ms after
// the cache was dropped and the same file was read again (Zen 5, 2
// threads). 2 MiB pages are contiguous, so a panel covers the cache's sets
// evenly whatever the placement. The memory is mapped 2 MiB aligned with
// transparent huge pages advised (Linux; elsewhere plain pages).
#pragma once

#include <cstddef>

namespace etac::rt {

constexpr size_t kHugePageBytes = size_t(2) << 20;

// `bytes` of zeroed memory (rounded up to whole 2 MiB pages), 2 MiB aligned;
// nullptr when the system has no memory for it.
void *allocatePages(size_t bytes);
// Returns what allocatePages(bytes) gave (nullptr: nothing).
void freePages(void *p, size_t bytes);

}  // namespace etac::rt
