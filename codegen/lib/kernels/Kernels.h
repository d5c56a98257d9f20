// The kernel writers, one family per file; Kernel.cpp dispatches to them. Each
// takes a Builder holding the op's parameters and returns the finished kernel.
#pragma once

#include <map>
#include <optional>
#include <string>

#include "KernelUtil.h"
#include "etac/ir/Error.h"

namespace etac::codegen::kernels {

HalideKernel linearKernel(Builder &b);  // Linear.cpp
HalideKernel swiGluKernel(Builder &b);  // SwiGLU.cpp
// Linear's epilogue: the op's "activation" (GELU or SiLU, read with their
// attributes from the op) applied to x, as the GELU/SiLU kernels compute it
// (Elementwise.cpp); x itself without one.
Expr activation(const Op &op, Expr x);
HalideKernel attentionKernel(Builder &b);                   // Attention.cpp
HalideKernel rmsNormKernel(Builder &b);                     // Norm.cpp
HalideKernel layerNormKernel(Builder &b);                   // Norm.cpp
HalideKernel convKernel(Builder &b);                        // Conv.cpp (2-D, group 1)
std::optional<HalideKernel> convGeneralKernel(Builder &b);  // ConvGeneral.cpp (any rank and group)
HalideKernel transposeKernel(Builder &b);                   // Layout.cpp
HalideKernel concatKernel(Builder &b);                      // Layout.cpp
std::optional<HalideKernel> sliceKernel(Builder &b);        // Layout.cpp (constant bounds only)
HalideKernel gatherKernel(Builder &b);                      // Gather.cpp
std::optional<HalideKernel> gatherNdKernel(Builder &b);     // Gather.cpp
HalideKernel positionsKernel(Builder &b);                   // Gather.cpp
std::optional<HalideKernel> batchNormTrainingKernel(
    Builder &b);  // Moments.cpp (BatchNormalization, training_mode 1)

// The lowering of each op kind that has a kernel: one table, filled by the
// families below (Kernel.cpp adds the single-kernel files). A writer returns
// nullopt when this instance has no kernel, or throws KernelUnsupported
// saying why.
struct KernelEntry {
  std::optional<HalideKernel> (*write)(Builder &) = nullptr;
  bool f32Only = false;  // the float math is written for f32 (other floats are refused)
  bool half = false;     // takes f16 operands (computed as f32, results rounded to f16)
};
using KernelTable = std::map<std::string, KernelEntry>;
void addElementwiseKernels(KernelTable &t);  // Elementwise.cpp: unary, binary, variadic, Where, Clip, Cast
void addReduceKernels(KernelTable &t);       // Reduce.cpp: Reduce*, ArgMax/Min, CumSum, Softmax family
void addBatchMatMulKernels(KernelTable &t);  // BatchMatMul.cpp: MatMul, Gemm
void addMovementKernels(KernelTable &t);     // Movement.cpp: Expand, Tile, Pad, Trilu, Range, Shape, ...
void addPoolKernels(KernelTable &t);         // Pool.cpp: MaxPool (with Indices), AveragePool
void addMomentKernels(KernelTable &t);       // Moments.cpp: InstanceNormalization, MeanVarianceNormalization
void addScatterKernels(KernelTable &t);      // Scatter.cpp: ScatterND, ScatterElements
void addTopKKernels(KernelTable &t);         // TopK.cpp
void addRopeKernels(KernelTable &t);         // Rope.cpp: RotaryEmbedding outside an Attention

// The common schedule of an elementwise-shaped output: innermost dim
// vectorised, the others fused and split into parallel chunks (knobs "vec":
// lanes, "grain": elements per parallel task). Returns the one-line
// description; schedules nothing when b is not manual.
std::string scheduleElementwise(Builder &b, Func out, const std::vector<Var> &v, const TensorType &t);
// A reduction `acc` feeding such an output `out` (of type o): computed per
// output vector, a vector of outputs accumulated at once (pure and update
// definitions vectorised over v[0]). Appends to b.schedule; nothing when b is
// not manual.
void scheduleAccumulator(Builder &b, Func acc, Func out, const std::vector<Var> &v, const TensorType &o);

}  // namespace etac::codegen::kernels
