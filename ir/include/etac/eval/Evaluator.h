// The reference evaluator: a plain, obviously-correct interpreter of every IR
// op on concrete tensors. It is the numerical ground truth for constant
// folding, for checking passes, for kernel tests and for `etac run
// --interpret`. Clarity beats speed here; Eigen does the matrix products.
#pragma once

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "etac/ir/Graph.h"

namespace etac {

// Computes an op's outputs from its inputs (null = absent optional input).
using EvalKernel = std::function<std::vector<Tensor>(const Op &op, const std::vector<const Tensor *> &in)>;

class EvalKernelRegistry {
 public:
  static EvalKernelRegistry &get();
  void add(const std::string &op, EvalKernel k);
  const EvalKernel *find(const std::string &op) const;

 private:
  std::map<std::string, EvalKernel> kernels_;
};

// Each eval/kernels/<Family>.cpp defines register<Family>Kernels(); the
// families are those of the op definitions (etac/ir/Families.def).
#define ETAC_OP_FAMILY(F) void register##F##Kernels(EvalKernelRegistry &r);
#include "etac/ir/Families.def"
#undef ETAC_OP_FAMILY

struct EvalOptions {
  // Check every computed tensor against the value's static type (dtype, rank,
  // constant dims, consistent symbol bindings): catches wrong shape functions.
  bool checkTypes = true;
};

// Runs one op. Throws etac::Error naming the op on failure.
std::vector<Tensor> evaluateOp(const Op &op, const std::vector<const Tensor *> &in);

// Runs the whole graph on named inputs; returns the graph outputs by name.
// Every graph input must be given, with a matching dtype and shape.
std::map<std::string, Tensor> evaluateGraph(const Graph &g, const std::map<std::string, Tensor> &inputs,
                                            const EvalOptions &opts = {});

// Random inputs for every graph input (floats ~ N(0,1), integers uniform in
// [0, 8), bools fair), with symbolic dims taken from `dims`; throws naming a
// symbol that has no value.
std::map<std::string, Tensor> randomInputs(const Graph &g, const SymbolBindings &dims, uint64_t seed = 0);

// max|a - b| / max|b| over all elements (0 when equal, infinity when the
// shapes or element types differ or a value is not finite where the other is).
double relativeError(const Tensor &a, const Tensor &b);

}  // namespace etac
