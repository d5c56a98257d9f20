// The contract between lowering (codegen/lib/Lower*.cpp, which turns the ops
// of an optimised graph into kernel calls) and the kernel library
// (codegen/lib/kernels/*.cpp, which writes one Halide pipeline per op).
//
// A kernel is a Halide pipeline for one IR op with the op's static dims baked
// in. Its arguments are, in order: one buffer per present operand of the op
// (operand order, absent optional operands skipped), then one buffer per
// result; every dynamic dim (text_len, the length after ILSA, ...) is read
// from the buffers' extents at run time, nothing else is passed. Buffers are
// dense row-major: dim 0 of the Halide buffer is the IR's last (innermost)
// axis. Identical kernels (same `key`) are compiled once.
#pragma once

#include <Halide.h>

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "etac/ir/Error.h"
#include "etac/ir/Graph.h"

namespace etac::codegen {

// The target family a schedule is written for.
enum class TargetFamily { X86Avx2, X86Avx512, Arm64Neon, Generic };
TargetFamily targetFamily(const Halide::Target &t);
// The L2 per core that schedules assume for a family: 2 MiB on AVX-512
// (Intel server parts; AMD Zen 4/5 have 1 MiB), 1 MiB on AVX2 and NEON,
// 512 KiB otherwise. A default for blocking decisions, not a measurement of
// the host: the knobs it sets are tunable (etac tune).
int64_t assumedL2Bytes(TargetFamily f);

// A schedule knob: a named integer a kernel writer reads through its Builder
// (block sizes, vector widths, unroll factors, parallel grain). Knobs change
// loop structure only, never the arithmetic: any candidate gives the same
// results (CodegenKnobs in tests/unit/CodegenKernelsTest.cpp checks it).
struct Knob {
  std::string name;
  int value = 0;                // the value the kernel was built with
  int defaultValue = 0;         // the hand-written schedule's choice
  std::vector<int> candidates;  // what `etac tune` tries (includes the default)
};

// What a schedule database (schedules.json, written by `etac tune`) says
// about one kernel: knob values, or an autoscheduler to use instead.
struct TunedSchedule {
  std::map<std::string, int> knobs;
  std::string autoscheduler;            // "" or adams2019 / mullapudi2016 / li2018
  double defaultMs = -1, tunedMs = -1;  // what tuning measured, for the record
};

// Kernel key -> tuned schedule, for one target (readScheduleDatabase in
// etac/codegen/Tune.h reads the file).
struct ScheduleDatabase {
  std::string path;    // the file, for error messages
  std::string target;  // the Halide target string it was tuned on
  std::map<std::string, TunedSchedule> kernels;
};

// The precision of the matrix products with constant weights (Linear,
// SwiGLU): fp32, or bf16 weights and activations (rounded to nearest even)
// with fp32 accumulation. Everything else is fp32 either way (docs/precision.md).
enum class Precision { FP32, BF16 };
const char *precisionName(Precision p);  // "fp32", "bf16"

// Whether kernels for `t` may use AVX512-BF16 dot products (vdpbf16ps): the
// target has Halide's avx512_sapphirerapids feature (see kernelObjectTarget).
bool hasBf16DotProduct(const Halide::Target &t);

struct KernelOptions {
  Halide::Target target = Halide::get_host_target();
  Precision precision = Precision::FP32;
  // Tuned schedules by kernel key (null or absent key: the defaults).
  const ScheduleDatabase *schedules = nullptr;
  // Schedule every kernel with this Halide autoscheduler instead of by hand
  // (adams2019, mullapudi2016, li2018); a kernel it fails on falls back to
  // its default schedule with a warning on stderr.
  std::string autoscheduler;
  // Values of the dynamic dims the autoscheduler's estimates assume
  // (absent symbols: kEstimateDim).
  std::map<std::string, int64_t> estimateDims;
  // Machine parallelism for the autoscheduler's cost model.
  int parallelism = 0;  // 0: the host's hardware threads
  bool manual = false;  // ignore autoschedulers (the fallback when one fails)
};

// A constant operand (a weight) that the kernel reads in a layout of its own,
// e.g. column panels [N/nr][K][nr]: whoever binds the kernel's arguments
// passes `pack(value)` for that operand instead of the value itself. The
// compiler does it once, when it writes weights.bin, so packing costs
// nothing at run time. Kernels pack only operands produced by Constant ops.
struct PackedOperand {
  size_t operand = 0;          // the op's operand index
  std::vector<int64_t> shape;  // of the packed tensor, IR order (outermost first)
  std::string layout;          // names the layout: a constant packed the same way is stored once
  DType dtype = DType::F32;    // of the packed tensor (bf16 weights: BF16)
  std::function<Tensor(const Tensor &)> pack;
};

constexpr int64_t kEstimateDim = 64;

// One op as a Halide pipeline, ready to compile ahead of time (or JIT in
// tests and `etac tune`): what codegen emits a kernel call for. (The
// reference evaluator's per-op functions are EvalKernel, etac/eval/Evaluator.h.)
struct HalideKernel {
  std::string key;  // dedupe key: op kind, static shapes, attributes, packed layouts, target family
  // What a schedule database lists the kernel by: the key without the packed
  // layouts, which follow from knob values (the panel width is nr).
  std::string scheduleKey;
  std::string opKind;  // "Linear", ...
  // One output Func per result, in result order. The compiled function takes
  // `arguments` followed by one output buffer per result.
  Halide::Pipeline pipeline;
  // The input buffers (present operands, in operand order): what
  // compile_to_static_library / compile_to_object take as their argument list.
  std::vector<Halide::Argument> arguments;
  std::vector<Halide::ImageParam> params;  // the same inputs, for binding buffers when JIT-compiling
  std::string schedule;                    // one line describing the schedule, for manifest.json
  std::vector<PackedOperand> packed;       // operands to bind in the kernel's own layout
  std::vector<Knob> knobs;                 // the knobs the kernel read, with the values used
  bool tuned = false;                      // a schedule database entry set its knobs
  std::string autoscheduler;               // the autoscheduler that scheduled it, if any
};

// Thrown by a kernel writer for an op instance it cannot write (an element
// type, an attribute, an operand computed at run time that must be a
// constant): the message says why, and lowering reports it with the op.
struct KernelUnsupported : Error {
  using Error::Error;
};

// Why `op` has no kernel, in a few words ("element type f16 is not
// supported", "no kernel for this op kind"), or "" if makeKernel gives one.
// Views and Constant have none and need none.
std::string whyNoKernel(const Op &op, const KernelOptions &opts);

// The op kinds makeKernel has a kernel writer for (etac ops, tests).
std::vector<std::string> kernelKinds();

// The Halide kernel for `op`, or nullopt if the op has no kernel because the
// generated code handles it without one (Reshape and other views, Constant)
// or it is not supported yet (then lowering reports it by name). With an
// autoscheduler, a kernel it fails on gets its default schedule and a
// warning on stderr.
std::optional<HalideKernel> makeKernel(const Op &op, const KernelOptions &opts);

// The same kernel with its hand-written schedule (for a kernel whose
// autoscheduled pipeline fails to compile).
std::optional<HalideKernel> makeManualKernel(const Op &op, const KernelOptions &opts);

// Whether the op is a pure view of its first operand (no data moves).
bool isView(const Op &op);

}  // namespace etac::codegen
