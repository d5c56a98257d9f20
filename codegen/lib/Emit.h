// Emission: the files of the generated library, from a lowered program.
// Every function writes one file (or one group of files) into `dir`.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "Lower.h"
#include "etac/codegen/Codegen.h"
#include "etac/passes/FrameSeparable.h"

namespace etac::codegen {

// etac compile --stream: the model's streaming form, its per-frame part and
// the rest lowered beside the full model (kernels etac_frame_* / etac_rest_*,
// weights after the full model's in the same weights.bin).
struct StreamParts {
  FrameSplit split;
  Program frame, rest;
  uint64_t weightBytes = 0;  // all three programs' weights.bin payload (the parts share run()'s copies)
};

// A kernel variant (Variants.h) of the library and its program: the same
// graph lowered for the variant's target, its kernels suffixed _<name>.
struct EmittedVariant {
  std::string name;
  std::vector<std::string> needs;  // CPU features, as CpuFeatures.inc names them
  std::string halideTarget;
  const Program *program = nullptr;
};

struct EmitInput {
  const Graph &graph;
  const Program &program;
  const CompileOptions &opts;
  std::string halideTarget;             // the Halide target string kernels were compiled for
  std::vector<unsigned char> weights;   // weights.bin: header, then the constants
  uint64_t fingerprint = 0;             // of the payload, checked when loading
  const StreamParts *stream = nullptr;  // with --stream
  // Best first; variants[0].program is `program`. One unless --target listed several.
  std::vector<EmittedVariant> variants;
};

// The contents of weights.bin for `p`, and their fingerprint.
void buildWeights(const Program &p, std::vector<unsigned char> &file, uint64_t &fingerprint);
// The same for programs whose weights share one file of `payloadBytes`
// after its header (weights at the same offset are one copy).
void buildWeights(const std::vector<const Program *> &ps, uint64_t payloadBytes,
                  std::vector<unsigned char> &file, uint64_t &fingerprint);

// include/<name>.h, include/<name>_c.h, src/<name>.cpp, src/etac_model.h (the
// runner's name for the model; the runner is codegen/library/Runner.cpp).
void emitSources(const std::string &dir, const EmitInput &in);
// Writes `text` to `path`, creating its folder; throws etac::Error on failure.
void writeFile(const std::string &path, const std::string &text);
// weights.bin, or src/<name>_weights.cpp with --embed-weights.
void emitWeights(const std::string &dir, const EmitInput &in);
// CMakeLists.txt and cmake/<name>Config.cmake.
void emitCMake(const std::string &dir, const EmitInput &in);
// manifest.json.
void emitManifest(const std::string &dir, const EmitInput &in);
// The runtime sources and HalideRuntime.h under src/ (embedded in etac).
void emitRuntimeFiles(const std::string &dir);

// A C identifier made from an IR name.
std::string identifier(const std::string &name);
// A C++ string literal of `s`, and a double printed exactly (%.17g), for
// the generated sources.
std::string cppString(const std::string &s);
std::string cppDouble(double x);
// A C++ initializer list of int64 literals ("1LL, -2LL").
std::string intList(const std::vector<int64_t> &v);

}  // namespace etac::codegen
