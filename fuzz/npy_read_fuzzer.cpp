// Fuzzes the runtime's .npy reader (parseNpy: the bytes of a file). It
// reports errors as strings, so it must never throw or crash.
#include <cstdint>
#include <cstdlib>

#include "etac/runtime/Npy.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  etac::rt::NpyArray a;
  std::string err = etac::rt::parseNpy(data, size, a);
  if (err.empty()) {
    // What it accepted must be self-consistent: as many bytes as the shape says.
    size_t n = etac::rt::npyElementSize(a.descr);
    for (int64_t d : a.shape) n *= static_cast<size_t>(d);
    if (n != a.data.size()) abort();
  }
  return 0;
}
