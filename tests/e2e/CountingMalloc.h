// Counting the heap, for the tests that a generated library's run() /
// push_frame() / step() make no heap call (contract/contract_test.cpp,
// stream_api/stream_api_test.cpp): this header defines the malloc family,
// which replaces libc's for the whole process (the library, libstdc++ and the
// Halide runtime included), so include it in one translation unit of a test
// program only. While g_counting is set, every call adds one to
// g_allocations. AddressSanitizer owns malloc itself: under it nothing is
// replaced, ETAC_UNDER_ASAN is defined and a test skips its count.
#pragma once

#include <atomic>
#include <cstddef>
#include <vector>

#if defined(__has_feature)
#if __has_feature(address_sanitizer)
#define ETAC_UNDER_ASAN 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__)
#define ETAC_UNDER_ASAN 1
#endif

static std::atomic<bool> g_counting{false};
static std::atomic<long> g_allocations{0};

#ifndef ETAC_UNDER_ASAN
extern "C" {
void *__libc_malloc(size_t);
void *__libc_calloc(size_t, size_t);
void *__libc_realloc(void *, size_t);
void *__libc_memalign(size_t, size_t);
static void note() {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
}
void *malloc(size_t n) {
  note();
  return __libc_malloc(n);
}
void *calloc(size_t n, size_t m) {
  note();
  return __libc_calloc(n, m);
}
void *realloc(void *p, size_t n) {
  note();
  return __libc_realloc(p, n);
}
void *memalign(size_t a, size_t n) {
  note();
  return __libc_memalign(a, n);
}
void *aligned_alloc(size_t a, size_t n) {
  note();
  return __libc_memalign(a, n);
}
int posix_memalign(void **p, size_t a, size_t n) {
  note();
  *p = __libc_memalign(a, n);
  return *p ? 0 : 12;  // ENOMEM
}
}
#endif

// The positive control of a no-heap check: the calls the counter sees
// around a deliberate allocation (> 0 unless the counting is broken).
inline long countedDeliberateAllocation() {
  g_allocations = 0;
  g_counting = true;
  {
    std::vector<char> v(4096, 1);
    asm volatile("" : : "r"(v.data()) : "memory");
  }
  g_counting = false;
  return g_allocations;
}
