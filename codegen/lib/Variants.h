// Kernel variants: `etac compile --target T1,T2,...` compiles every kernel
// once per target, and the generated library picks, once at construction,
// the best variant the CPU can run (codegen/library/CpuFeatures.inc).
//
// A variant's needs are the CPU features its objects may use: those of the
// LLVM CPU its kernels are compiled for (KernelObject.h: Halide picks the CPU
// from the target's features, e.g. haswell for avx2, which also brings BMI,
// LZCNT and MOVBE; etac's cooperlake for avx512_sapphirerapids), named as
// CpuFeatures.inc checks them (CPUID and XCR0 on x86, HWCAP on arm).
#pragma once

#include <Halide.h>

#include <string>
#include <vector>

namespace etac::codegen {

struct Variant {
  std::string name;                // "avx2", "avx512_skylake", ...: the kernels' symbol suffix
  std::string spec;                // as given on the command line ("host", "x86-64-linux-avx2")
  Halide::Target target;           // parseTargetSpec(spec)
  std::vector<std::string> needs;  // CPU features the objects may use (CpuFeatures.inc's names)
};

// The variants of a --target list ("a,b,c"; one entry: one variant), the
// best first: the one needing the most features (the list's order among
// equals). Throws etac::Error, naming the flag, for an entry that is not a
// target, two entries with the same name (same features), or entries of
// different architectures or operating systems.
std::vector<Variant> parseVariants(const std::string &spec);

// The CPU features the objects compiled for `t` may use.
std::vector<std::string> cpuFeaturesNeeded(const Halide::Target &t);

// The target of the one Halide runtime a library links (halide_runtime.o):
// what every variant's target has (Halide's runtime-compatible target), so
// that it runs wherever the lowest variant does.
Halide::Target runtimeTarget(const std::vector<Variant> &variants);

}  // namespace etac::codegen
