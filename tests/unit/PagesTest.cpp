// Whole-page memory for a Model's weights and arena
// (runtime/include/etac/runtime/Pages.h).
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <fstream>
#include <string>

#include "etac/runtime/Pages.h"

namespace {

using etac::rt::allocatePages;
using etac::rt::freePages;
using etac::rt::kHugePageBytes;

// Whether the mapping that holds p is advised for huge pages: its entry in
// /proc/self/smaps lists "hg" among its VmFlags (Linux).
bool advisedHuge(const void *p) {
  std::ifstream smaps("/proc/self/smaps");
  std::string line;
  bool inside = false;
  uintptr_t at = reinterpret_cast<uintptr_t>(p);
  while (std::getline(smaps, line)) {
    unsigned long lo = 0, hi = 0;
    if (std::sscanf(line.c_str(), "%lx-%lx ", &lo, &hi) == 2) {
      inside = lo <= at && at < hi;
      continue;
    }
    if (inside && line.rfind("VmFlags:", 0) == 0) return line.find(" hg") != std::string::npos;
  }
  return false;
}

TEST(Pages, AlignedZeroedAndAdvisedHuge) {
  for (size_t bytes : {size_t(1), size_t(4096), kHugePageBytes, 3 * kHugePageBytes + 17}) {
    char *p = static_cast<char *>(allocatePages(bytes));
    ASSERT_NE(p, nullptr) << bytes;
    EXPECT_EQ(reinterpret_cast<uintptr_t>(p) % kHugePageBytes, 0u) << bytes;
    for (size_t i = 0; i < bytes; i += 4093) EXPECT_EQ(p[i], 0) << bytes << " at " << i;
    EXPECT_EQ(p[bytes - 1], 0);
    std::memset(p, 0x5a, bytes);  // all of it is writable
#if defined(__linux__)
    EXPECT_TRUE(advisedHuge(p)) << bytes;
#endif
    freePages(p, bytes);
  }
  freePages(nullptr, 0);  // nothing to return
}

}  // namespace
