// See Variants.h.
#include "Variants.h"

#include <algorithm>
#include <set>

#include "KernelObject.h"
#include "etac/codegen/Tune.h"
#include "etac/ir/Error.h"

namespace etac::codegen {

namespace {

using F = Halide::Target::Feature;

// CpuFeatures.inc's names, in the order they are printed.
const char *const kFeatureOrder[] = {
    "ssse3",    "sse4_1",     "sse4_2",     "popcnt",      "avx",         "avx2",     "fma",
    "fma4",     "f16c",       "bmi1",       "bmi2",        "lzcnt",       "movbe",    "prfchw",
    "adx",      "avx512f",    "avx512cd",   "avx512bw",    "avx512dq",    "avx512vl", "avx512pf",
    "avx512er", "avx512ifma", "avx512vbmi", "avx512_vnni", "avx512_bf16", "asimddp",  "fphp",
    "asimdhp",  "atomics",    "asimdrdm",   "crc32",       "sve",         "sve2"};

// The features of the LLVM CPU Halide 14 compiles an x86 target for
// (CodeGen_X86::mcpu: the first of these the target has), with etac's
// cooperlake for avx512_sapphirerapids (KernelObject.h).
std::set<std::string> x86CpuFeatures(const Halide::Target &t) {
  std::set<std::string> penryn = {"ssse3", "sse4_1"};
  std::set<std::string> sandybridge = penryn;
  sandybridge.insert({"sse4_2", "popcnt", "avx"});
  std::set<std::string> haswell = sandybridge;
  haswell.insert({"avx2", "fma", "f16c", "bmi1", "bmi2", "lzcnt", "movbe"});
  std::set<std::string> skylake = haswell;
  skylake.insert({"prfchw", "adx", "avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"});
  if (t.has_feature(F::AVX512_SapphireRapids)) {
    skylake.insert({"avx512_vnni", "avx512_bf16"});  // cooperlake
    return skylake;
  }
  if (t.has_feature(F::AVX512_Cannonlake)) {
    skylake.insert({"avx512ifma", "avx512vbmi"});
    return skylake;
  }
  if (t.has_feature(F::AVX512_Skylake)) return skylake;
  if (t.has_feature(F::AVX512_KNL)) {
    haswell.insert({"prfchw", "adx", "avx512f", "avx512cd", "avx512pf", "avx512er"});
    return haswell;
  }
  if (t.has_feature(F::AVX2)) return haswell;
  if (t.has_feature(F::AVX)) return sandybridge;
  if (t.has_feature(F::SSE41)) return penryn;
  return {};  // k8: x86-64's baseline
}

// The attributes Halide 14 adds to the CPU (CodeGen_X86::mattrs), AMX left
// out as KernelObject.cpp leaves it out.
void addX86Attributes(const Halide::Target &t, std::set<std::string> &s) {
  if (t.has_feature(F::FMA)) s.insert("fma");
  if (t.has_feature(F::FMA4)) s.insert("fma4");
  if (t.has_feature(F::F16C)) s.insert("f16c");
  if (t.features_any_of({F::AVX512, F::AVX512_KNL, F::AVX512_Skylake, F::AVX512_Cannonlake}))
    s.insert({"avx512f", "avx512cd"});
  if (t.has_feature(F::AVX512_KNL)) s.insert({"avx512pf", "avx512er"});
  if (t.features_any_of({F::AVX512_Skylake, F::AVX512_Cannonlake}))
    s.insert({"avx512vl", "avx512bw", "avx512dq"});
  if (t.has_feature(F::AVX512_Cannonlake)) s.insert({"avx512ifma", "avx512vbmi"});
  if (t.has_feature(F::AVX512_SapphireRapids)) s.insert({"avx512_vnni", "avx512_bf16"});
}

// 64-bit ARM: Advanced SIMD is the baseline; these are the extensions
// Halide's ARM code generator turns on.
void addArmAttributes(const Halide::Target &t, std::set<std::string> &s) {
  if (t.has_feature(F::ARMDotProd)) s.insert("asimddp");
  if (t.has_feature(F::ARMFp16)) s.insert({"fphp", "asimdhp"});
  if (t.has_feature(F::ARMv81a)) s.insert({"atomics", "asimdrdm", "crc32"});
  if (t.has_feature(F::SVE)) s.insert("sve");
  if (t.has_feature(F::SVE2)) s.insert({"sve", "sve2"});
}

// A variant's name: its most specific instruction-set feature.
std::string variantName(const Halide::Target &t) {
  if (t.arch == Halide::Target::X86) {
    for (auto [f, name] : {std::pair{F::AVX512_SapphireRapids, "avx512_sapphirerapids"},
                           {F::AVX512_Cannonlake, "avx512_cannonlake"},
                           {F::AVX512_Skylake, "avx512_skylake"},
                           {F::AVX512_KNL, "avx512_knl"},
                           {F::AVX512, "avx512"},
                           {F::AVX2, "avx2"},
                           {F::AVX, "avx"},
                           {F::SSE41, "sse41"}})
      if (t.has_feature(f)) return name;
    return t.bits == 64 ? "x86_64" : "x86";
  }
  if (t.arch == Halide::Target::ARM) {
    for (auto [f, name] : {std::pair{F::SVE2, "sve2"},
                           {F::SVE, "sve"},
                           {F::ARMDotProd, "arm_dot_prod"},
                           {F::ARMFp16, "arm_fp16"},
                           {F::ARMv81a, "armv81a"}})
      if (t.has_feature(f)) return name;
    return t.bits == 64 ? "arm64" : "arm";
  }
  std::string s = t.to_string();
  std::replace(s.begin(), s.end(), '-', '_');
  return s;
}

}  // namespace

std::vector<std::string> cpuFeaturesNeeded(const Halide::Target &t) {
  std::set<std::string> s;
  if (t.arch == Halide::Target::X86) {
    s = x86CpuFeatures(t);
    addX86Attributes(t, s);
  } else if (t.arch == Halide::Target::ARM && t.bits == 64) {
    addArmAttributes(t, s);
  }
  std::vector<std::string> r;
  for (const char *f : kFeatureOrder)
    if (s.count(f)) r.push_back(f);
  return r;
}

std::vector<Variant> parseVariants(const std::string &spec) {
  std::vector<Variant> vs;
  for (size_t start = 0;;) {
    size_t end = spec.find(',', start);
    std::string one = spec.substr(start, end == std::string::npos ? std::string::npos : end - start);
    check(!one.empty(), "--target '", spec, "': an empty target in the list");
    Variant v;
    v.spec = one;
    v.target = parseTargetSpec(one);
    v.name = variantName(v.target);
    v.needs = cpuFeaturesNeeded(v.target);
    for (const Variant &w : vs) {
      check(w.name != v.name, "--target '", spec, "': ", w.spec, " and ", one, " are both variant '", v.name,
            "' (name variants by their instruction set: avx2, avx512_skylake, ...)");
      check(w.target.arch == v.target.arch && w.target.bits == v.target.bits && w.target.os == v.target.os,
            "--target '", spec, "': ", w.spec, " and ", one,
            " are for different architectures or operating systems; one library is for one of each");
    }
    vs.push_back(std::move(v));
    if (end == std::string::npos) break;
    start = end + 1;
  }
  std::stable_sort(vs.begin(), vs.end(),
                   [](const Variant &a, const Variant &b) { return a.needs.size() > b.needs.size(); });
  return vs;
}

Halide::Target runtimeTarget(const std::vector<Variant> &variants) {
  Halide::Target r = variants.at(0).target;
  for (size_t i = 1; i < variants.size(); ++i) {
    Halide::Target both;
    check(r.get_runtime_compatible_target(variants[i].target, both), "--target: ", variants[0].spec, " and ",
          variants[i].spec, " have no Halide runtime in common");
    r = both;
  }
  return jitTarget(r);
}

}  // namespace etac::codegen
