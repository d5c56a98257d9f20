// Files etac writes into every generated library, embedded into etac at
// build time (codegen/EmbedFiles.cmake): the runtime's sources and Halide's
// HalideRuntime.h and the library's model-independent code (codegen/library/),
// so neither the source tree nor Halide's headers are needed where the
// generated library is built.
#pragma once

#include <cstddef>
#include <string>

namespace etac::codegen {

struct EmbeddedFile {
  const char *path;  // relative to OUT/src
  const char *text;
};

extern const EmbeddedFile kEmbeddedFiles[];
extern const size_t kNumEmbeddedFiles;

// The text of the embedded file at `path` (EmitPackage.cpp). Paths under
// paste/ are pasted into generated files rather than written beside them.
const char *embeddedText(const std::string &path);

}  // namespace etac::codegen
