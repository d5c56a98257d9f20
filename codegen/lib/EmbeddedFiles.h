// Files etac writes into every generated library, embedded into etac at
// build time (codegen/EmbedFiles.cmake): the runtime's sources and Halide's
// HalideRuntime.h, so neither the source tree nor Halide's headers are needed
// where the generated library is built.
#pragma once

#include <cstddef>

namespace etac::codegen {

struct EmbeddedFile {
  const char *path;  // relative to OUT/src
  const char *text;
};

extern const EmbeddedFile kEmbeddedFiles[];
extern const size_t kNumEmbeddedFiles;

}  // namespace etac::codegen
