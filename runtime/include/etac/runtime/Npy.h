// Reading and writing NumPy .npy files (format versions 1-3, little-endian,
// C order). Part of the runtime, which generated code links: plain C++ with
// no dependency on the compiler, errors reported as strings, never thrown.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace etac::rt {

struct NpyArray {
  std::string descr;  // numpy dtype string: "<f4", "<i8", "|b1", ...
  std::vector<int64_t> shape;
  std::vector<unsigned char> data;  // row-major element bytes
};

// Returns an empty string on success, else what is wrong with the file.
std::string readNpy(const std::string &path, NpyArray &out);
std::string parseNpy(const unsigned char *bytes, size_t size, NpyArray &out);
// Writes to `path` through a temporary file renamed into place, so a failed
// write never leaves a partial file.
std::string writeNpy(const std::string &path, const NpyArray &a);

// Bytes per element of a descr, or 0 if unsupported.
size_t npyElementSize(const std::string &descr);

}  // namespace etac::rt
