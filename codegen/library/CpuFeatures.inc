// What the CPU this library runs on can execute, and which of the library's
// kernel variants it runs: `etac compile --target T1,T2,...` compiles every
// kernel once per target (codegen/lib/Variants.h); the model picks one once,
// at construction, before any kernel (or Halide's runtime) runs.
// Included by the generated NAME.cpp inside `namespace NAME { namespace {`,
// after <cpuid.h> (x86) or <sys/auxv.h> (Linux on 64-bit ARM), <cstdlib>,
// <cstring> and <string>, and the model's tables, which it reads:
//   kNumVariants, kVariantNames[] (best first), kVariantNeeds[] (each the
//   comma-separated CPU features its kernels may use, named as below).
// Environment:
//   ETAC_VARIANT=NAME    run that variant, or refuse (not in the library, or
//                        the CPU lacks a feature it needs) instead of choosing;
//   ETAC_CPU_LACKS=F,... treat these features as absent (to test the refusals
//                        and the choice on any CPU; it never adds a feature).

// One feature: where CPUID (or HWCAP) reports it, and the register state the
// OS must save for it (XCR0: 0x6 for the AVX registers, 0xe6 for AVX-512's).
struct CpuFeatureBit {
  const char *name;
  int word;  // x86: 0 = leaf 1 ECX, 1 = leaf 7 EBX, 2 = leaf 7 ECX, 3 = leaf 7 EDX, 4 = leaf 7.1 EAX,
             // 5 = leaf 0x80000001 ECX, 6 = leaf 1 EDX; arm: 0 = AT_HWCAP, 1 = AT_HWCAP2
  int bit;
  unsigned xcr0;
};

#if defined(__x86_64__) || defined(__i386__)
const CpuFeatureBit kCpuFeatureBits[] = {
    {"ssse3", 0, 9, 0},          {"sse4_1", 0, 19, 0},
    {"sse4_2", 0, 20, 0},        {"popcnt", 0, 23, 0},
    {"avx", 0, 28, 0x6},         {"fma", 0, 12, 0x6},
    {"f16c", 0, 29, 0x6},        {"movbe", 0, 22, 0},
    {"avx2", 1, 5, 0x6},         {"bmi1", 1, 3, 0},
    {"bmi2", 1, 8, 0},           {"adx", 1, 19, 0},
    {"avx512f", 1, 16, 0xe6},    {"avx512dq", 1, 17, 0xe6},
    {"avx512ifma", 1, 21, 0xe6}, {"avx512pf", 1, 26, 0xe6},
    {"avx512er", 1, 27, 0xe6},   {"avx512cd", 1, 28, 0xe6},
    {"avx512bw", 1, 30, 0xe6},   {"avx512vl", 1, 31, 0xe6},
    {"avx512vbmi", 2, 1, 0xe6},  {"avx512_vnni", 2, 11, 0xe6},
    {"avx512_bf16", 4, 5, 0xe6}, {"lzcnt", 5, 5, 0},
    {"prfchw", 5, 8, 0},         {"fma4", 5, 16, 0x6},
};
#elif defined(__aarch64__) && defined(__linux__)
const CpuFeatureBit kCpuFeatureBits[] = {
    {"fphp", 0, 9, 0},      {"asimdhp", 0, 10, 0}, {"atomics", 0, 8, 0}, {"crc32", 0, 7, 0},
    {"asimdrdm", 0, 12, 0}, {"asimddp", 0, 20, 0}, {"sve", 0, 22, 0},    {"sve2", 1, 1, 0},
};
#else
const CpuFeatureBit kCpuFeatureBits[] = {{"", 0, 0, 0}};  // no feature can be checked: none is present
#endif

// Whether `name` is in the comma-separated `list`.
bool cpu_list_has(const char *list, const std::string &name) {
  for (const char *p = list; p && *p;) {
    const char *end = std::strchr(p, ',');
    size_t n = end ? size_t(end - p) : std::strlen(p);
    if (n == name.size() && std::strncmp(p, name.c_str(), n) == 0) return true;
    p = end ? end + 1 : nullptr;
  }
  return false;
}

// Whether the CPU (and the OS, for register state) has the feature; one
// that this file cannot check counts as absent.
bool cpu_has(const std::string &name) {
  if (cpu_list_has(std::getenv("ETAC_CPU_LACKS"), name)) return false;
  for (const CpuFeatureBit &f : kCpuFeatureBits) {
    if (name != f.name) continue;
#if defined(__x86_64__) || defined(__i386__)
    struct Regs {
      unsigned r[7] = {}, xcr0 = 0;
      Regs() {
        unsigned a = 0, b = 0, c = 0, d = 0;
        if (__get_cpuid(1, &a, &b, &c, &d)) r[0] = c, r[6] = d;
        if (__get_cpuid_count(7, 0, &a, &b, &c, &d)) r[1] = b, r[2] = c, r[3] = d;
        if (__get_cpuid_count(7, 1, &a, &b, &c, &d)) r[4] = a;
        if (__get_cpuid(0x80000001u, &a, &b, &c, &d)) r[5] = c;
        if (r[0] & (1u << 27)) {  // OSXSAVE: xgetbv says which register state the OS saves
          unsigned hi = 0;
          __asm__ volatile("xgetbv" : "=a"(xcr0), "=d"(hi) : "c"(0));
        }
      }
    };
    static const Regs regs;
    return (regs.r[f.word] & (1u << f.bit)) && (regs.xcr0 & f.xcr0) == f.xcr0;
#elif defined(__aarch64__) && defined(__linux__)
    unsigned long caps = getauxval(f.word == 0 ? AT_HWCAP : AT_HWCAP2);
    return (caps >> f.bit) & 1u;
#else
    return false;
#endif
  }
  return false;
}

// The features of the comma-separated `needs` the CPU lacks, ", "-separated.
std::string cpu_lacks(const char *needs) {
  std::string lacks;
  for (const char *p = needs; p && *p;) {
    const char *end = std::strchr(p, ',');
    std::string f(p, end ? size_t(end - p) : std::strlen(p));
    if (!cpu_has(f)) lacks += (lacks.empty() ? "" : ", ") + f;
    p = end ? end + 1 : nullptr;
  }
  return lacks;
}

std::string variant_list() {
  std::string r;
  for (int v = 0; v < kNumVariants; ++v) r += (v ? ", " : "") + std::string(kVariantNames[v]);
  return r;
}

// The variant to run (ETAC_VARIANT's, or the best the CPU can run), or -1
// with `why` set to one line naming what is missing.
int choose_variant(std::string &why) {
  const char *forced = std::getenv("ETAC_VARIANT");
  if (forced && *forced) {
    for (int v = 0; v < kNumVariants; ++v) {
      if (std::strcmp(forced, kVariantNames[v]) != 0) continue;
      std::string lacks = cpu_lacks(kVariantNeeds[v]);
      if (lacks.empty()) return v;
      why = std::string("ETAC_VARIANT=") + forced + ": the CPU lacks " + lacks + ", which variant " + forced +
            " needs (variants: " + variant_list() + ")";
      return -1;
    }
    why = std::string("ETAC_VARIANT=") + forced +
          " is not a variant of this library (variants: " + variant_list() + ")";
    return -1;
  }
  for (int v = 0; v < kNumVariants; ++v)
    if (cpu_lacks(kVariantNeeds[v]).empty()) return v;
  // Name what the least demanding variant lacks.
  const int last = kNumVariants - 1;
  why = std::string("this library's kernels need at least variant ") + kVariantNames[last] +
        " (variants: " + variant_list() + "); the CPU lacks " + cpu_lacks(kVariantNeeds[last]);
  return -1;
}
