// The kernel writers, one family per file; Kernel.cpp dispatches to them. Each
// takes a Builder holding the op's parameters and returns the finished kernel.
#pragma once

#include "KernelUtil.h"
#include "etac/ir/Error.h"

namespace etac::codegen::kernels {

Kernel linearKernel(Builder &b);        // Linear.cpp
Kernel swiGluKernel(Builder &b);        // SwiGLU.cpp
Kernel attentionKernel(Builder &b);     // Attention.cpp
Kernel rmsNormKernel(Builder &b);       // Norm.cpp
Kernel layerNormKernel(Builder &b);     // Norm.cpp
// Elementwise.cpp: unary ops (GELU, SiLU, Neg, Exp, ...) and broadcasting
// binary ops (Add, Sub, Mul, Div, ...); nullopt for kinds it does not know.
std::optional<Kernel> elementwiseKernel(Builder &b);
std::optional<Kernel> reduceKernel(Builder &b);  // Reduce.cpp: ReduceSum, ReduceMean, ReduceMax
Kernel convKernel(Builder &b);          // Conv.cpp
Kernel transposeKernel(Builder &b);     // Layout.cpp
Kernel concatKernel(Builder &b);        // Layout.cpp
std::optional<Kernel> sliceKernel(Builder &b);  // Layout.cpp (constant bounds only)
Kernel gatherKernel(Builder &b);        // Gather.cpp
Kernel positionsKernel(Builder &b);     // Gather.cpp

// The common schedule of an elementwise-shaped output: innermost dim
// vectorised, the others fused and split into parallel chunks (knobs "vec":
// lanes, "grain": elements per parallel task). Returns the one-line
// description; schedules nothing when b is not manual.
std::string scheduleElementwise(Builder &b, Func out, const std::vector<Var> &v, const TensorType &t);

}  // namespace etac::codegen::kernels
