// fold-constants: evaluates ops whose operands are all constants with the
// reference evaluator and replaces them by Constant ops. Results much larger
// than their operands (Expand of a scalar to a big mask, say) are left alone
// so that folding never bloats the weights, and placeholder weights (graph-only
// import) are never folded: their values are unknown.
#include "etac/eval/Evaluator.h"
#include "etac/passes/Pass.h"

namespace etac {

namespace {

constexpr int64_t kAlwaysFoldElements = 4096;

// Absent operands count as constant; placeholder weights (unknown contents,
// graph-only import) do not.
bool isConstant(const Value *v) {
  return !v || (v->producer && v->producer->kind == "Constant" && !v->producer->getTensor("value").isPlaceholder());
}

class FoldConstantsPass : public Pass {
 public:
  std::string name() const override { return "fold-constants"; }
  std::string description() const override { return "Evaluate ops whose operands are all constants"; }
  bool run(Graph &g) override {
    bool changed = false;
    // Folding inserts Constant ops; walk the ops that exist now, in order, so
    // that chains fold in one sweep.
    std::vector<Op *> ops;
    for (const auto &op : g.ops()) ops.push_back(op.get());
    for (Op *op : ops) {
      if (op->kind == "Constant" || !std::all_of(op->inputs.begin(), op->inputs.end(), isConstant)) continue;
      std::vector<const Tensor *> args;
      int64_t inElements = 0;
      for (const Value *in : op->inputs) {
        args.push_back(in ? &in->producer->getTensor("value") : nullptr);
        if (in) inElements += args.back()->numel();
      }
      std::vector<Tensor> results = evaluateOp(*op, args);
      int64_t outElements = 0;
      for (const Tensor &t : results) outElements += t.numel();
      if (outElements > std::max(kAlwaysFoldElements, inElements)) continue;
      for (size_t i = 0; i < results.size(); ++i) {
        // The constant takes over the folded value's name, to keep the IR readable.
        Value *old = op->outputs[i];
        std::string name = old->name;
        g.rename(old, name + ".folded");
        Op *c = g.addOp("Constant", {}, {{"value", results[i]}}, {{name, results[i].type()}}, op);
        g.replaceAllUsesWith(old, c->output());
      }
      changed = true;
    }
    if (changed) g.eraseDeadOps();
    return changed;
  }
};

}  // namespace

std::unique_ptr<Pass> createFoldConstantsPass() { return std::make_unique<FoldConstantsPass>(); }

}  // namespace etac
