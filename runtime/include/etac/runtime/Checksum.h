// The checksum of a weights payload: computed by `etac compile` when it
// writes weights.bin and recomputed by the generated library before it uses
// the weights, so a truncated, corrupted or swapped file is refused instead
// of producing wrong trajectories. Not cryptographic: it catches accidents,
// not an attacker who can also rewrite the library.
//
// Four independent multiply-rotate lanes over 8-byte words, so the check
// runs near memory bandwidth (a 450 MB payload costs tens of milliseconds at
// construction, never in run()).
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

namespace etac::rt {

inline uint64_t checksum(const void *data, size_t bytes) {
  constexpr uint64_t kP1 = 0x9E3779B185EBCA87ULL, kP2 = 0xC2B2AE3D27D4EB4FULL;
  auto rotl = [](uint64_t x, int r) { return (x << r) | (x >> (64 - r)); };
  auto lane = [&](uint64_t h, uint64_t w) { return rotl(h ^ (w * kP2), 31) * kP1; };
  const unsigned char *p = static_cast<const unsigned char *>(data);
  uint64_t h[4] = {kP1, kP2, ~kP1, ~kP2};
  size_t i = 0;
  for (; i + 32 <= bytes; i += 32)
    for (int l = 0; l < 4; ++l) {
      uint64_t w;
      std::memcpy(&w, p + i + 8 * l, 8);
      h[l] = lane(h[l], w);
    }
  uint64_t r = bytes * kP1;
  for (int l = 0; l < 4; ++l) r = lane(r, h[l]);
  for (; i < bytes; ++i) r = lane(r, p[i]);
  return r ^ (r >> 29);
}

}  // namespace etac::rt
