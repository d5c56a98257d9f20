// Every op kind the IR defines compiles (issue 12: whatever the interpreter
// evaluates also compiles): it has a kernel, is a view or a constant, is
// lowered by the runtime (a fallback), or is rewritten before lowering; the
// few that are refused say why here. A new op kind without a kernel fails
// this test, and so does a listed one that gains a kernel.
#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <set>

#include "etac/codegen/Kernel.h"
#include "etac/ir/OpRegistry.h"

namespace etac::test {
namespace {

TEST(CodegenCoverage, EveryOpKindHasALowering) {
  // Not a kernel, by design.
  static const std::map<std::string, const char *> other = {
      {"Constant", "a weight"},
      {"Reshape", "a view"},
      {"Identity", "a view"},
      {"Squeeze", "a view"},
      {"Unsqueeze", "a view"},
      {"Flatten", "a view"},
      {"Block", "inlined before lowering"},
      {"ILSAAttention", "split into its Attention kernel and the runtime scoring before lowering"},
      {"Split", "runtime fallback"},
      {"ILSAAnchors", "runtime fallback"},
      {"ILSAScore", "runtime fallback"},
      {"ILSAProbeScore", "runtime fallback"},
      {"ILSASelect", "runtime fallback"},
      {"NonZero", "refused: its result shape depends on the data"},
      {"Einsum", "decomposed at ONNX import (frontend/lib/Einsum.h); an .etair Einsum is refused by name"},
  };
  std::vector<std::string> kernels = codegen::kernelKinds();
  std::set<std::string> names;
  for (const std::string &n : OpRegistry::get().names()) {
    names.insert(n);
    bool hasKernel = std::find(kernels.begin(), kernels.end(), n) != kernels.end();
    auto it = other.find(n);
    EXPECT_TRUE(hasKernel || it != other.end()) << n << " has no kernel, fallback or other lowering";
    EXPECT_FALSE(hasKernel && it != other.end()) << n << " has a kernel but is listed as: " << it->second;
  }
  for (const auto &[n, why] : other) EXPECT_TRUE(names.count(n)) << n << " is listed but is not an op kind";
}

}  // namespace
}  // namespace etac::test
