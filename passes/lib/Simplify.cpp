// Algebraic simplifications for the canonicalizer: ops that compute their
// first operand unchanged are bypassed. Each rule is one line: the op kind and
// the condition under which it is a no-op.
#include "Simplify.h"

#include <functional>

#include "etac/ir/OpKinds.h"

namespace etac {

namespace {

bool isConstantScalarEqualTo(const Value *v, double x) {
  if (!constantOf(v)) return false;
  const Tensor &t = *constantOf(v);
  if (t.isPlaceholder()) return false;  // unknown contents
  for (int64_t i = 0; i < t.numel(); ++i)
    if (t.getDouble(i) != x) return false;
  return t.numel() > 0;
}

// The result has exactly the operand's type, so bypassing it changes nothing
// downstream (no broadcasting, no dtype change).
bool sameTypeAsInput(const Op &op) {
  return op.inputs[0] && op.outputs[0]->type == op.inputs[0]->type;
}

struct NoOpRule {
  const char *kind;
  std::function<bool(const Op &)> isNoOp;
};

const std::vector<NoOpRule> &rules() {
  static const std::vector<NoOpRule> r = {
      {"Identity", [](const Op &) { return true; }},
      {"Dropout", [](const Op &op) { return op.outputs.size() == 1 && sameTypeAsInput(op); }},
      {"Cast", sameTypeAsInput},
      {"Reshape", [](const Op &op) { return sameTypeAsInput(op) && op.outputs[0]->type.isStatic(); }},
      {"Expand", [](const Op &op) { return sameTypeAsInput(op) && op.outputs[0]->type.isStatic(); }},
      {"Squeeze", [](const Op &op) { return sameTypeAsInput(op) && op.outputs[0]->type.isStatic(); }},
      {"Unsqueeze", [](const Op &op) { return sameTypeAsInput(op) && op.outputs[0]->type.isStatic(); }},
      {"Add", [](const Op &op) { return sameTypeAsInput(op) && isConstantScalarEqualTo(op.input(1), 0.0); }},
      {"Sub", [](const Op &op) { return sameTypeAsInput(op) && isConstantScalarEqualTo(op.input(1), 0.0); }},
      {"Mul", [](const Op &op) { return sameTypeAsInput(op) && isConstantScalarEqualTo(op.input(1), 1.0); }},
      {"Div", [](const Op &op) { return sameTypeAsInput(op) && isConstantScalarEqualTo(op.input(1), 1.0); }},
  };
  return r;
}

}  // namespace

bool bypassNoOps(Graph &g) {
  bool changed = false;
  // replaceAllUsesWith may append ops: iterate over a snapshot.
  std::vector<Op *> ops;
  for (const auto &op : g.ops()) ops.push_back(op.get());
  for (Op *op : ops) {
    for (const NoOpRule &rule : rules()) {
      if (op->kind != rule.kind || !op->inputs.size() || !op->inputs[0] || !rule.isNoOp(*op)) continue;
      if (op->outputs[0] == op->inputs[0]) continue;
      g.replaceAllUsesWith(op->outputs[0], op->inputs[0]);
      changed = true;
    }
  }
  if (changed) {
    g.topoSort();
    g.eraseDeadOps();
  }
  return changed;
}

}  // namespace etac
