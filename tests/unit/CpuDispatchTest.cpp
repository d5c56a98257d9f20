// Run-time kernel dispatch (etac compile --target A,B): the generated
// library's CPU check (codegen/library/CpuFeatures.inc, compiled here as in
// every generated NAME.cpp) against the kernel's /proc/cpuinfo flags, its
// choice of variant and refusals, and the compiler's side
// (codegen/lib/Variants.h): what each target needs, names, order, the
// runtime's target, and that every feature a variant can need is one the
// library can check.
#include <gtest/gtest.h>
#include <stdlib.h>
#if defined(__x86_64__) || defined(__i386__)
#include <cpuid.h>
#elif defined(__aarch64__) && defined(__linux__)
#include <sys/auxv.h>
#endif

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <set>
#include <sstream>
#include <string>

#include "EmbeddedFiles.h"
#include "Variants.h"
#include "etac/ir/Error.h"

namespace cputest {
namespace {
constexpr int kNumVariants = 3;
const char *const kVariantNames[] = {"big", "mid", "base"};
const char *const kVariantNeeds[] = {"avx2,avx512f,avx512bw", "avx2", ""};
#include "CpuFeatures.inc"
}  // namespace
}  // namespace cputest

namespace {

using namespace etac::codegen;

// The flags of the first CPU in /proc/cpuinfo: what the kernel saw in CPUID
// (and left on: it clears AVX flags the OS does not save the state of).
std::set<std::string> procFlags() {
  std::ifstream f("/proc/cpuinfo");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("flags", 0) == 0) {
      std::istringstream ss(line.substr(line.find(':') + 1));
      std::set<std::string> r;
      for (std::string w; ss >> w;) r.insert(w);
      return r;
    }
  return {};
}

// Sets (or, with nullptr, clears) an environment variable for one scope.
struct ScopedEnv {
  std::string name;
  ScopedEnv(const char *n, const char *v) : name(n) {
    if (v)
      setenv(n, v, 1);
    else
      unsetenv(n);
  }
  ~ScopedEnv() { unsetenv(name.c_str()); }
};

#if defined(__x86_64__) || defined(__i386__)
TEST(CpuDispatch, FeatureBitsAgreeWithProcCpuinfo) {
  std::set<std::string> flags = procFlags();
  if (flags.empty()) GTEST_SKIP() << "no /proc/cpuinfo flags";
  ScopedEnv clear("ETAC_CPU_LACKS", nullptr);
  // Linux's names where they differ from CpuFeatures.inc's. LZCNT (Linux's
  // "abm") is not compared: some kernels do not list it (this 6.18 guest on
  // a Zen 5 does not, though CPUID reports it).
  auto linuxName = [](const std::string &f) -> std::string { return f == "prfchw" ? "3dnowprefetch" : f; };
  int checked = 0;
  for (const cputest::CpuFeatureBit &b : cputest::kCpuFeatureBits) {
    if (std::string(b.name) == "lzcnt") continue;
    EXPECT_EQ(cputest::cpu_has(b.name), flags.count(linuxName(b.name)) == 1) << b.name;
    ++checked;
  }
  EXPECT_GE(checked, 25);
}
#endif

TEST(CpuDispatch, ChoosesTheBestVariantTheCpuRuns) {
  ScopedEnv clear("ETAC_CPU_LACKS", nullptr);
  ScopedEnv none("ETAC_VARIANT", nullptr);
  std::string why;
  int v = cputest::choose_variant(why);
  const int want = cputest::cpu_has("avx512f") && cputest::cpu_has("avx512bw") && cputest::cpu_has("avx2") ? 0
                   : cputest::cpu_has("avx2")                                                              ? 1
                                              : 2;
  EXPECT_EQ(v, want) << why;
  {
    ScopedEnv lacks("ETAC_CPU_LACKS", "avx512bw");
    EXPECT_EQ(cputest::choose_variant(why), cputest::cpu_has("avx2") ? 1 : 2);
  }
  {
    ScopedEnv lacks("ETAC_CPU_LACKS", "avx2");
    EXPECT_EQ(cputest::choose_variant(why), 2);  // the baseline needs nothing
  }
}

TEST(CpuDispatch, ForcedVariantsAndRefusals) {
  std::string why;
  {
    ScopedEnv force("ETAC_VARIANT", "base");
    EXPECT_EQ(cputest::choose_variant(why), 2);
  }
  {
    ScopedEnv force("ETAC_VARIANT", "mid");
    ScopedEnv lacks("ETAC_CPU_LACKS", "avx2");
    EXPECT_EQ(cputest::choose_variant(why), -1);
    EXPECT_EQ(why,
              "ETAC_VARIANT=mid: the CPU lacks avx2, which variant mid needs (variants: big, mid, base)");
  }
  {
    ScopedEnv force("ETAC_VARIANT", "huge");
    EXPECT_EQ(cputest::choose_variant(why), -1);
    EXPECT_EQ(why, "ETAC_VARIANT=huge is not a variant of this library (variants: big, mid, base)");
  }
  EXPECT_EQ(cputest::cpu_lacks("avx2,no_such_feature"),
            cputest::cpu_has("avx2") ? "no_such_feature" : "avx2, no_such_feature");
}

TEST(CpuDispatch, WhatEachTargetNeeds) {
  auto needs = [](const char *t) {
    std::vector<std::string> v = cpuFeaturesNeeded(Halide::Target(t));
    return std::set<std::string>(v.begin(), v.end());
  };
  // Halide compiles avx2 for LLVM's haswell: BMI, LZCNT and MOVBE come with it.
  std::set<std::string> avx2 = needs("x86-64-linux-avx2");
  for (const char *f : {"avx", "avx2", "fma", "f16c", "bmi1", "bmi2", "lzcnt", "movbe"})
    EXPECT_TRUE(avx2.count(f)) << f;
  EXPECT_FALSE(avx2.count("avx512f"));
  std::set<std::string> sk = needs("x86-64-linux-avx512_skylake");
  for (const char *f : {"avx2", "avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"})
    EXPECT_TRUE(sk.count(f)) << f;
  EXPECT_FALSE(sk.count("avx512_bf16"));
  std::set<std::string> spr = needs("x86-64-linux-avx512_sapphirerapids");
  EXPECT_TRUE(spr.count("avx512_bf16") && spr.count("avx512_vnni") && spr.count("avx512bw"));
  for (const std::string &f : spr) EXPECT_EQ(f.find("amx"), std::string::npos) << f;  // compiled without AMX
  EXPECT_TRUE(needs("x86-64-linux").empty());
  EXPECT_TRUE(needs("arm-64-linux").empty());
  EXPECT_EQ(needs("arm-64-linux-arm_dot_prod"), std::set<std::string>{"asimddp"});
}

TEST(CpuDispatch, EveryNeedIsCheckedByTheLibrary) {
  // The library's table, as shipped (both architectures' rows).
  std::string inc = embeddedText("etac_lib/CpuFeatures.inc");
  for (const char *t :
       {"x86-64-linux-sse41", "x86-64-linux-avx", "x86-64-linux-avx2-fma-f16c", "x86-64-linux-avx512",
        "x86-64-linux-avx512_knl", "x86-64-linux-avx512_skylake", "x86-64-linux-avx512_cannonlake",
        "x86-64-linux-avx512_sapphirerapids", "x86-64-linux-fma4", "arm-64-linux-arm_dot_prod-arm_fp16",
        "arm-64-linux-armv81a", "arm-64-linux-sve2"})
    for (const std::string &f : cpuFeaturesNeeded(Halide::Target(t)))
      EXPECT_NE(inc.find("{\"" + f + "\","), std::string::npos) << t << " needs " << f;
}

TEST(CpuDispatch, VariantNamesOrderAndRuntime) {
  std::vector<Variant> vs =
      parseVariants("x86-64-linux-avx2-fma,x86-64-linux-avx2-fma-avx512-avx512_skylake");
  ASSERT_EQ(vs.size(), 2u);
  EXPECT_EQ(vs[0].name, "avx512_skylake");  // best first, whatever the list's order
  EXPECT_EQ(vs[1].name, "avx2");
  Halide::Target rt = runtimeTarget(vs);  // what both have: AVX2 and FMA, not AVX-512
  EXPECT_TRUE(rt.has_feature(Halide::Target::AVX2) && rt.has_feature(Halide::Target::FMA));
  EXPECT_FALSE(rt.has_feature(Halide::Target::AVX512) || rt.has_feature(Halide::Target::AVX512_Skylake));
  EXPECT_EQ(parseVariants("arm-64-linux").at(0).name, "arm64");
  EXPECT_THROW(parseVariants("x86-64-linux-avx2,x86-64-linux-avx2"), etac::Error);
  EXPECT_THROW(parseVariants("x86-64-linux-avx2,arm-64-linux"), etac::Error);
  EXPECT_THROW(parseVariants("x86-64-linux-avx2,nonsense"), etac::Error);
}

}  // namespace
