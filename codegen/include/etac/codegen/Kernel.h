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
#include <optional>
#include <string>
#include <vector>

#include "etac/ir/Graph.h"

namespace etac::codegen {

// The target family a schedule is written for.
enum class TargetFamily { X86Avx2, X86Avx512, Arm64Neon, Generic };
TargetFamily targetFamily(const Halide::Target &t);

struct KernelOptions {
  Halide::Target target = Halide::get_host_target();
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
  std::function<Tensor(const Tensor &)> pack;
};

struct Kernel {
  std::string key;    // dedupe key: op kind, static shapes, attributes, target family
  std::string opKind; // "Linear", ...
  // One output Func per result, in result order. The compiled function takes
  // `arguments` followed by one output buffer per result.
  Halide::Pipeline pipeline;
  // The input buffers (present operands, in operand order): what
  // compile_to_static_library / compile_to_object take as their argument list.
  std::vector<Halide::Argument> arguments;
  std::vector<Halide::ImageParam> params;  // the same inputs, for binding buffers when JIT-compiling
  std::string schedule;  // one line describing the schedule, for manifest.json
  std::vector<PackedOperand> packed;  // operands to bind in the kernel's own layout
};

// The Halide kernel for `op`, or nullopt if the op has no kernel because the
// generated code handles it without one (Reshape and other views, Constant)
// or it is not supported yet (then lowering reports it by name).
std::optional<Kernel> makeKernel(const Op &op, const KernelOptions &opts);

// Whether the op is a pure view of its first operand (no data moves).
bool isView(const Op &op);

}  // namespace etac::codegen
