// Writing one compiled kernel (a Halide module built with NoRuntime) as an
// object file, with the LLVM CPU etac means by the target's features.
#pragma once

#include <Halide.h>

#include <string>

namespace etac::codegen {

// Halide 14 compiles avx512_sapphirerapids for LLVM's sapphirerapids CPU,
// which has AVX512-FP16 and AMX. etac uses the feature for AVX512-BF16 (and
// VNNI) only, which Sapphire Rapids and AMD Zen 4/5 all have, so kernels of
// such targets are compiled for LLVM's cooperlake CPU (AVX512 + VNNI + BF16)
// with Halide's AVX512 attributes minus AMX: on a CPU without AVX512-FP16 a
// kernel moving 16-bit lanes would otherwise die of SIGILL on vmovsh. Other
// targets are compiled as Halide compiles them.
void writeKernelObject(const Halide::Module &m, const Halide::Target &t, const std::string &path);

// The target Halide's own runtime (halide_runtime.o) is compiled for, and
// kernels are JIT-compiled for (etac tune), where Halide chooses LLVM's CPU
// itself: `t` without avx512_sapphirerapids, which neither the runtime nor
// an fp32 schedule needs.
Halide::Target jitTarget(const Halide::Target &t);

}  // namespace etac::codegen
