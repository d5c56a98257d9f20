// Shared pieces of the kernel writers (codegen/lib/kernels/*.cpp): IR types to
// Halide buffer parameters with the static dims baked in, output constraints,
// the vector width of a target, and the kernel key.
//
// Axis convention: an IR value of rank r is a Halide buffer of r dims with
// Halide dim 0 = IR axis r-1 (innermost). `hdim(r, axis)` converts.
#pragma once

#include <Halide.h>

#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "etac/codegen/Kernel.h"

namespace etac::codegen::kernels {

using Halide::Expr;
using Halide::Func;
using Halide::ImageParam;
using Halide::RDom;
using Halide::Var;

inline int hdim(size_t rank, int64_t axis) {
  return static_cast<int>(rank) - 1 - static_cast<int>(axis);
}

// The identity of max (lowest) and of min (highest) in type t: -inf/+inf for
// floats, the type's bounds otherwise.
inline Expr lowest(Halide::Type t) {
  return t.is_float() ? Halide::Internal::make_const(t, -std::numeric_limits<double>::infinity()) : t.min();
}
inline Expr highest(Halide::Type t) {
  return t.is_float() ? Halide::Internal::make_const(t, std::numeric_limits<double>::infinity()) : t.max();
}

// A sliding window's geometry (Conv, MaxPool, AveragePool) over the spatial
// dims of x [N, C, spatial...]: explicit pads (auto_pad resolved, which
// needs static spatial dims), strides and dilations, one per spatial dim.
struct WindowGeometry {
  std::vector<int64_t> pads, strides, dilations;
};
WindowGeometry windowGeometry(const Op &op, const TensorType &x, const std::vector<int64_t> &kernel);

// The Halide element type of an IR dtype (throws for the ones kernels do not take).
Halide::Type halideType(DType t);

// f32 lanes per native vector of the target (8 on AVX2, 16 on AVX-512, 4 on NEON).
int vectorWidth(const Halide::Target &t);

// The threads the kernels are scheduled for: KernelOptions::parallelism, or
// the compiling host's hardware threads when that is 0.
int machineThreads(const KernelOptions &opts);

// Extent of IR axis `axis` of `t` if it is a compile-time constant, else -1.
int64_t staticExtent(const TensorType &t, int64_t axis);

// The values of an operand produced by a Constant op (Slice bounds, axes), or
// null when it is computed at run time.
const Tensor *constantOperand(const Op &op, size_t i);

// Thrown by Builder::finish when the autoscheduler fails on the kernel
// (makeKernel then builds the kernel with its default schedule).
struct AutoscheduleError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Everything a kernel writer builds: the parameters in operand order, the
// outputs in result order, and the schedule line.
struct Builder {
  const Op &op;
  const KernelOptions &opts;
  std::vector<ImageParam> params;  // one per operand, null ImageParam for absent ones
  std::vector<Func> outputs;
  std::string schedule;
  std::vector<PackedOperand> packed;  // operands whose parameter reads a packed layout
  std::string key;          // HalideKernel::scheduleKey, known before building (the database lookup)
  std::vector<Knob> knobs;  // read so far
  const TunedSchedule *tuned = nullptr;  // the database entry for `key`, if any
  std::string autoscheduler;             // non-empty: no hand-written schedule
  bool bf16DotProducts = false;          // products to lower to vdpbf16ps (MatMul.h: makeBf16BroadcastPass)
  // Added to the kernel's key: what makes its code differ that the op and
  // packed layouts do not show (bf16 products of activations only).
  std::string keyNote;

  Builder(const Op &op, const KernelOptions &opts);
  // The value of schedule knob `name`: the database's if it lists this
  // kernel, else `def`. `candidates` are what tuning tries (`def` is added);
  // a database value outside them is an error naming the file. A knob must
  // only change the schedule, never the results.
  int knob(const std::string &name, int def, std::vector<int> candidates);
  // Whether the kernel writer schedules by hand (false: an autoscheduler
  // will, which refuses partially scheduled pipelines).
  bool manual() const { return autoscheduler.empty(); }
  // The parameter of operand i (must be present).
  ImageParam &in(size_t i) { return params.at(i); }
  bool has(size_t i) const { return op.input(i) != nullptr; }
  // Whether operand i is produced by a Constant op (a weight that may be packed).
  bool isConstant(size_t i) const;
  const TensorType &inType(size_t i) const { return op.input(i)->type; }
  const TensorType &outType(size_t i = 0) const { return op.output(i)->type; }
  int vec() const { return vectorWidth(opts.target); }
  TargetFamily family() const { return targetFamily(opts.target); }
  // Pure vars x0 (innermost), x1, ... for a Func of `rank` dims.
  static std::vector<Var> vars(size_t rank);
  static std::vector<Expr> exprs(const std::vector<Var> &v) { return {v.begin(), v.end()}; }
  // Registers `f` as result i: constrains its output buffer to the result type.
  void output(Func f);
  // The finished kernel: constraints checked, key and arguments filled in.
  HalideKernel finish();
};

// The divisors of n among `values` (for unroll and split knobs that must divide).
std::vector<int> dividing(int64_t n, const std::vector<int> &values);

// How many sets of an L1 data cache of 64-byte lines and 64 sets (the x86
// cores we target) rows `strideBytes` apart fall into: 1 for a multiple of
// 4 KiB, 64 for a stride that is not a whole number of lines.
int64_t l1SetsOfRows(int64_t strideBytes);

// An index read from the data (Gather*, Scatter*) into a dim of extent n:
// negative ones count from the end, as ONNX says; one outside [-n, n) fails
// the kernel (Halide::require: run() returns an error naming `op`) instead of
// reading or writing out of bounds. The result is also clamped into [0, n),
// so Halide bounds the access by the buffer.
Expr checkedIndex(const Op &op, Expr raw, Expr n);
// GatherElements / ScatterElements address data by the indices' own
// coordinates off `axis`: throws KernelUnsupported unless every such dim of
// operand `indices` provably fits the data's (operand 0).
void requireIndicesFit(const Op &op, size_t indices, int64_t axis);

// Dense row-major constraints on a buffer of IR type `t`: min 0, static
// extents fixed, stride of dim 0 one and every other the product below it.
void constrainDense(Halide::OutputImageParam p, const TensorType &t);

}  // namespace etac::codegen::kernels
