// fold-constants: evaluates ops whose operands are all constants with the
// reference evaluator and replaces them by Constant ops. Results much larger
// than their operands (Expand of a scalar to a big mask, say) are left alone
// so that folding never bloats the weights, and placeholder weights (graph-only
// import) are never folded: their values are unknown. A small integer value
// whose elements shape inference knows exactly (its shape value, all dims
// static: Shape of a static tensor, and the Slice/Concat/Gather chains of
// it that exports build) folds too, whatever its operands.
#include <optional>

#include "EvalConstants.h"
#include "etac/eval/Evaluator.h"
#include "etac/ir/OpKinds.h"
#include "etac/ir/OpRegistry.h"
#include "etac/ir/Verifier.h"
#include "etac/passes/Pass.h"

namespace etac {

Tensor evaluateOnConstants(Graph &g, const std::string &kind, const std::vector<Tensor> &operands,
                           std::map<std::string, Attribute> attrs, const Op *before) {
  std::vector<Value *> vs;
  std::set<const Op *> made;
  for (const Tensor &t : operands) {
    Op *c = g.addOp("Constant", {}, {{"value", t}}, {{"eval.operand", t.type()}}, before);
    made.insert(c);
    vs.push_back(c->output());
  }
  Op *op = g.addOp(kind, vs, std::move(attrs),
                   {{"eval.result", TensorType::unranked(operands.at(0).dtype())}}, before);
  made.insert(op);
  op->output()->type = inferOpTypes(*op).at(0);
  std::vector<const Tensor *> in;
  for (const Tensor &t : operands) in.push_back(&t);
  Tensor r = evaluateOp(*op, in).at(0);
  g.eraseOps(made);
  return r;
}

namespace {

constexpr int64_t kAlwaysFoldElements = 4096;

// Absent operands count as constant; placeholder weights (unknown contents,
// graph-only import) do not.
bool isConstant(const Value *v) {
  return !v || (constantOf(v) && !constantOf(v)->isPlaceholder());
}

// The tensor of `v` if shape inference knows every element: an integer value
// of static shape whose shape value has only constant dims.
std::optional<Tensor> knownShapeValue(const Value &v) {
  if (!v.shapeValue || !v.type.ranked || (v.type.dtype != DType::I64 && v.type.dtype != DType::I32))
    return std::nullopt;
  std::vector<int64_t> shape;
  int64_t n = 1;
  for (const Dim &d : v.type.dims) {
    if (!d.isConstant()) return std::nullopt;
    shape.push_back(d.value());
    n *= d.value();
  }
  if (n != static_cast<int64_t>(v.shapeValue->size())) return std::nullopt;
  Tensor t(v.type.dtype, shape);
  for (int64_t i = 0; i < n; ++i) {
    const Dim &d = (*v.shapeValue)[i];
    if (!d.isConstant()) return std::nullopt;
    if (v.type.dtype == DType::I64)
      t.data<int64_t>()[i] = d.value();
    else
      t.data<int32_t>()[i] = static_cast<int32_t>(d.value());
  }
  return t;
}

class FoldConstantsPass : public Pass {
 public:
  std::string name() const override { return "fold-constants"; }
  std::string description() const override { return "Evaluate ops whose operands are all constants"; }
  bool run(Graph &g) override {
    bool changed = false;
    inferGraphTypes(g);  // the shape values, which a parsed graph does not carry yet
    // Folding inserts Constant ops; walk the ops that exist now, in order, so
    // that chains fold in one sweep.
    std::vector<Op *> ops;
    for (const auto &op : g.ops()) ops.push_back(op.get());
    for (Op *op : ops) {
      if (op->kind == kind::Constant) continue;
      if (op->outputs.size() == 1 && !std::all_of(op->inputs.begin(), op->inputs.end(), isConstant)) {
        if (std::optional<Tensor> t = knownShapeValue(*op->output())) {
          Value *old = op->output();
          std::string name = old->name;
          g.rename(old, name + ".folded");
          Op *c = g.addOp("Constant", {}, {{"value", *t}}, {{name, t->type()}}, op);
          g.replaceAllUsesWith(old, c->output());
          changed = true;
        }
        continue;
      }
      if (!std::all_of(op->inputs.begin(), op->inputs.end(), isConstant)) continue;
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

std::unique_ptr<Pass> createFoldConstantsPass() {
  return std::make_unique<FoldConstantsPass>();
}

}  // namespace etac
