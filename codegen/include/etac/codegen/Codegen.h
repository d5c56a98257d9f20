// Compiling an optimised graph into a standalone C++ inference library: the
// one entry point of codegen for the driver. Lowering (Lower.h) gives every op
// a Halide kernel, a runtime fallback or a view; the memory plan
// (MemoryPlan.h) places intermediates in one arena; emission writes OUT/.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "etac/codegen/Kernel.h"
#include "etac/ir/Graph.h"

namespace etac::codegen {

// A dynamic dim without --max-dim gets this maximum.
constexpr int64_t kDefaultMaxDim = 256;

struct CompileOptions {
  std::string name = "model";              // C++ namespace, library and file names
  std::string target = "host";             // host, or a Halide target string (x86-64-linux-avx2, ...)
  Precision precision = Precision::FP32;   // of the products with constant weights (Kernel.h)
  std::map<std::string, int64_t> maxDims;  // per symbolic dim; absent: kDefaultMaxDim
  bool embedWeights = false;               // weights compiled into the library instead of weights.bin
  bool profile = false;                    // run() times every step; Model::profile_report() (Profile.h)
  bool force = false;                      // replace an existing OUT not written by etac
  // Also a streaming API (push_frame/step/reset) over the model's
  // frame-separable prefix (etac/passes/FrameSeparable.h).
  bool stream = false;
  std::string source;               // the model file, for the manifest
  std::vector<std::string> passes;  // the pipeline that produced the graph, for the manifest
  bool progress = true;             // "[N/M] kernel ..." on stderr
  // A schedule database (schedules.json from `etac tune`): kernels it lists
  // get its knob values, the others their defaults. Must be for `target`.
  std::string schedules;
  // Schedule kernels with a Halide autoscheduler (adams2019, mullapudi2016,
  // li2018) instead of by hand, except those the database lists; estimates
  // at `estimateDims` (absent: kEstimateDim).
  std::string autoscheduler;
  std::map<std::string, int64_t> estimateDims;
  // Where kernels come from: makeKernel unless set (tests plug in their own).
  std::function<std::optional<HalideKernel>(const Op &, const KernelOptions &)> kernels;
};

struct CompileSummary {
  size_t kernels = 0;        // distinct compiled Halide kernels
  size_t kernelCalls = 0;    // ops lowered to a kernel call
  size_t fallbackCalls = 0;  // ops lowered to a runtime fallback
  size_t views = 0;          // ops lowered to an alias of their input
  uint64_t arenaBytes = 0;   // the planned arena
  uint64_t sumBytes = 0;     // all intermediates side by side
  uint64_t weightBytes = 0;
  uint64_t scratchBytesPerThread = 0;  // the kernels' temporaries (compiled libraries only)
  size_t unboundedScratchKernels = 0;  // kernels whose scratch has no static bound
  size_t tunedKernels = 0;             // kernels whose schedule came from the database
  size_t autoscheduledKernels = 0;     // kernels an autoscheduler scheduled (failures not counted)
  size_t autoscheduleFailures = 0;     // autoscheduled kernels Halide did not compile (default schedule used)
  std::vector<std::string> variants;   // the kernel variants (--target A,B,...), best first
};

// "fp32" or "bf16"; anything else is an error naming the flag.
Precision parsePrecision(const std::string &s);

// Writes the library for `g` (inlining its Block ops first) into `outDir`,
// through `outDir.tmp-XXXXXX` renamed into place. Throws etac::Error - before
// writing anything - if an op has neither a kernel nor a fallback (the message
// lists the op kinds), a shape is not static or symbolic over the inputs'
// dims, or `outDir` exists, is not empty and was not written by etac (unless
// `force`).
CompileSummary compileModel(Graph &g, const std::string &outDir, const CompileOptions &opts);

// The lowering and memory plan alone, compiling and writing nothing; ops
// without a kernel or fallback count as kernel calls (`missing` gets their
// kinds), so the plan can be seen before every kernel exists.
CompileSummary planModel(Graph &g, const CompileOptions &opts, std::map<std::string, int> *missing = nullptr);

}  // namespace etac::codegen
