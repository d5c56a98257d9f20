// The weights file (weights.bin), defined once: `etac compile` writes it with
// writeWeightsHeader and the generated library checks it with
// checkWeightsFile before using a byte of it.
//
//   bytes 0-7    magic "ETACWTS1"
//   bytes 8-15   the file's size in bytes (u64, little-endian as the host)
//   bytes 16-23  checksum of the payload (Checksum.h), which also names the
//                compilation: the library records it and refuses another
//   bytes 24-63  zero
//   bytes 64-    the payload: each constant at the offset the compiler chose
#pragma once

#include <cstdint>
#include <cstring>
#include <string>

#include "etac/runtime/Checksum.h"

namespace etac::rt {

constexpr char kWeightsMagic[8] = {'E', 'T', 'A', 'C', 'W', 'T', 'S', '1'};
constexpr uint64_t kWeightsHeaderBytes = 64;

// Fills the header of `file` (`size` bytes, payload already in place).
inline void writeWeightsHeader(unsigned char *file, uint64_t size, uint64_t fingerprint) {
  std::memset(file, 0, kWeightsHeaderBytes);
  std::memcpy(file, kWeightsMagic, 8);
  std::memcpy(file + 8, &size, 8);
  std::memcpy(file + 16, &fingerprint, 8);
}

// What is wrong with `file` (`size` bytes) as the weights of the compilation
// that recorded `expectedSize` and `expectedFingerprint`, or "" if nothing:
// the header, then every byte of the payload against the checksum.
inline std::string checkWeightsFile(const unsigned char *file, uint64_t size, uint64_t expectedSize,
                                    uint64_t expectedFingerprint) {
  if (size < kWeightsHeaderBytes || std::memcmp(file, kWeightsMagic, 8) != 0)
    return "is not an etac weights file (no ETACWTS1 header)";
  uint64_t fileBytes = 0, fingerprint = 0;
  std::memcpy(&fileBytes, file + 8, 8);
  std::memcpy(&fingerprint, file + 16, 8);
  if (fileBytes != size)
    return "is truncated or padded: it has " + std::to_string(size) + " bytes, its header says " +
           std::to_string(fileBytes);
  if (size != expectedSize || fingerprint != expectedFingerprint)
    return "holds the weights of another compilation (" + std::to_string(size) + " bytes, checksum " +
           std::to_string(fingerprint) + "; this library was compiled with " + std::to_string(expectedSize) +
           " bytes, checksum " + std::to_string(expectedFingerprint) + ")";
  if (checksum(file + kWeightsHeaderBytes, size - kWeightsHeaderBytes) != fingerprint)
    return "is corrupted: the checksum of its contents does not match its header";
  return "";
}

}  // namespace etac::rt
