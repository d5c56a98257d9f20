// makeKernel: dispatch from an op to the kernel family that writes its Halide
// pipeline (one family per file of this folder, declared in Kernels.h).
#include "etac/codegen/Kernel.h"

#include <iostream>

#include "Kernels.h"

namespace etac::codegen {

TargetFamily targetFamily(const Halide::Target &t) {
  if (t.arch == Halide::Target::X86)
    return t.has_feature(Halide::Target::AVX512_Skylake) ? TargetFamily::X86Avx512
           : t.has_feature(Halide::Target::AVX2)         ? TargetFamily::X86Avx2
                                                         : TargetFamily::Generic;
  if (t.arch == Halide::Target::ARM && t.bits == 64) return TargetFamily::Arm64Neon;
  return TargetFamily::Generic;
}

bool isView(const Op &op) {
  return op.kind == "Reshape" || op.kind == "Identity" || op.kind == "Squeeze" || op.kind == "Unsqueeze" ||
         op.kind == "Flatten";
}

namespace {

// The float math is written for f32: an op with another float type (or an
// unranked operand) has no kernel.
bool supportedTypes(const Op &op) {
  for (const Value *v : op.inputs)
    if (v && (!v->type.ranked || (isFloat(v->type.dtype) && v->type.dtype != DType::F32))) return false;
  for (const Value *v : op.outputs)
    if (!v->type.ranked || (isFloat(v->type.dtype) && v->type.dtype != DType::F32)) return false;
  return true;
}

}  // namespace

namespace {

std::optional<Kernel> buildKernel(const Op &op, const KernelOptions &opts) {
  using namespace kernels;
  if (isView(op) || op.kind == "Constant" || !supportedTypes(op)) return std::nullopt;
  const std::string &k = op.kind;
  Builder b(op, opts);
  if (k == "Linear") return linearKernel(b);
  if (k == "SwiGLU") return swiGluKernel(b);
  if (k == "Attention") return attentionKernel(b);
  if (k == "RMSNorm") return rmsNormKernel(b);
  if (k == "LayerNormalization") {
    if (op.outputs.size() != 1) return std::nullopt;  // mean / inv-std results: not yet
    return layerNormKernel(b);
  }
  if (k == "ReduceSum" || k == "ReduceMean" || k == "ReduceMax") return reduceKernel(b);
  if (k == "Conv") return convKernel(b);
  if (k == "Transpose") return transposeKernel(b);
  if (k == "Concat") return concatKernel(b);
  if (k == "Slice") return sliceKernel(b);
  if (k == "Gather") return gatherKernel(b);
  if (k == "Positions") return positionsKernel(b);
  return elementwiseKernel(b);
}

}  // namespace

std::optional<Kernel> makeManualKernel(const Op &op, const KernelOptions &opts) {
  KernelOptions manual = opts;
  manual.manual = true;
  return buildKernel(op, manual);
}

std::optional<Kernel> makeKernel(const Op &op, const KernelOptions &opts) {
  try {
    return buildKernel(op, opts);
  } catch (const kernels::AutoscheduleError &e) {
    // Only the autoscheduler's failures fall back; a kernel writer's own
    // Halide errors are bugs and stay errors.
    std::optional<Kernel> k = makeManualKernel(op, opts);
    std::string msg = e.what();
    if (size_t nl = msg.find('\n'); nl != std::string::npos) msg = msg.substr(0, nl);
    std::cerr << "etac: warning: the autoscheduler failed on kernel " << (k ? k->key : op.kind) << " (" << msg
              << "); using its default schedule\n";
    return k;
  }
}

}  // namespace etac::codegen
