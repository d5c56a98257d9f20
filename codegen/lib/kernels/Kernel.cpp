// makeKernel: dispatch from an op to the kernel family that writes its Halide
// pipeline.
#include "etac/codegen/Kernel.h"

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

std::optional<Kernel> makeKernel(const Op &op, const KernelOptions &opts) { return std::nullopt; }

}  // namespace etac::codegen
