// Fuzzes the ONNX importer. importOnnx reads a file (it needs the model's
// folder for external data), so each input is written to model.onnx in a
// private temporary folder: external data locations then resolve inside an
// empty folder and can never reach real files.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "etac/frontend/OnnxImporter.h"
#include "etac/ir/Error.h"

static char dir[] = "/tmp/etac-fuzz-onnx-XXXXXX";

// libFuzzer ends with exit(): remove the folder then.
static void removeModelDir() {
  std::remove((std::string(dir) + "/model.onnx").c_str());
  std::remove(dir);
}

static const std::string &modelPath() {
  static std::string path = [] {
    if (!mkdtemp(dir)) abort();
    atexit(removeModelDir);
    return std::string(dir) + "/model.onnx";
  }();
  return path;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  const std::string &path = modelPath();
  FILE *f = fopen(path.c_str(), "wb");
  if (!f) abort();
  if (size && fwrite(data, 1, size, f) != size) abort();
  fclose(f);
  try {
    etac::importOnnx(path);
  } catch (const etac::Error &) {
    // A clear error is the expected outcome for most inputs; anything else
    // escaping (std::bad_alloc, std::out_of_range, ...) is a bug.
  }
  return 0;
}
