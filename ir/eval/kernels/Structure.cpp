// Evaluator kernels of the structural ops (ir/lib/ops/Structure.cpp).
#include "EvalUtil.h"

namespace etac {

namespace eval {

namespace {

// A Block runs its body on its operands: body input i gets operand i, result
// j is body output j. The body checks its own types as any graph does.
EvalResults block(const Op &op, const Args &in) {
  check(op.regions.size() == 1, op.describe(), ": expects 1 region (the body), got ", op.regions.size());
  const Graph &body = *op.regions[0];
  check(body.inputs.size() == in.size(), op.describe(), ": has ", in.size(), " operands but its body has ",
        body.inputs.size(), " inputs");
  std::map<std::string, Tensor> inputs;
  for (size_t i = 0; i < in.size(); ++i) {
    check(in[i] != nullptr, op.describe(), ": operand ", i, " is absent");
    inputs[body.inputs[i]->name] = *in[i];
  }
  std::map<std::string, Tensor> outputs = evaluateGraph(body, inputs);
  EvalResults results;
  for (const Value *v : body.outputs) results.push_back(outputs.at(v->name));
  return results;
}

}  // namespace

}  // namespace eval

void registerStructureKernels(EvalKernelRegistry &r) {
  r.add("Block", eval::block);
}

}  // namespace etac
