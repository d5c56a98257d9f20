// pack-qkv (a lowering pass): an Attention whose q, k and v are three
// Linears of one x by constant weights becomes one Linear by the weights
// side by side, [K, Nq + Nk + Nv], and an Attention {packed = [Nq, Nk, Nv]}
// that reads q, k and v as column blocks of its result (etac/ir/PackedQkv.h).
// One product reads x once, and its wider N keeps both cores busier: in
// etac_gemm_bench at the bench LLM's shape, rows dynamic and weights cold
// (as in a model's run), 448 x 1024 x 3072 ran at 400-407 GFLOP/s against
// 317-370 for 448 x 1024 x 1024; in the bench model the LLM's q/k/v
// products took 56.2-57.1 ms per run against 58.8-59.5 (docs/passes.md).
//
// Exact: each column of a product depends only on its weight column, so the
// packed product's blocks are q, k and v bit for bit (the kernel sums over K
// in the same order whatever N is). The Linears must have no activation or
// residual, biases on all three or none, and no reader but this Attention.
#include "EvalConstants.h"
#include "etac/ir/OpKinds.h"
#include "etac/ir/PackedQkv.h"
#include "etac/passes/Pass.h"

namespace etac {

namespace {

// The Linear producing v if it can join a packed product over x, else null.
Op *packableLinear(const Graph &g, Value *v, const std::map<const Value *, int> &uses) {
  Op *l = v ? v->producer : nullptr;
  if (!l || l->kind != kind::Linear || l->input(3) || !l->getString("activation", "").empty()) return nullptr;
  if (g.isGraphOutput(v) || uses.at(v) != 1) return nullptr;
  const Tensor *w = constantOf(l->input(1));
  if (!w || w->rank() != 2 || (l->input(2) && !constantOf(l->input(2)))) return nullptr;
  return l;
}

// The constants behind `parts`, concatenated along `axis` by the evaluator's Concat.
Tensor concatenated(Graph &g, const std::vector<Value *> &parts, int64_t axis, const Op *before) {
  std::vector<Tensor> tensors;
  for (const Value *v : parts) tensors.push_back(*constantOf(v));
  return evaluateOnConstants(g, "Concat", tensors, {{"axis", axis}}, before);
}

class PackQkvPass : public Pass {
 public:
  std::string name() const override { return "pack-qkv"; }
  std::string description() const override {
    return "Compute an Attention's q, k and v Linears of one input as one Linear (Attention {packed})";
  }
  bool run(Graph &g) override {
    std::map<const Value *, int> uses;
    for (const auto &op : g.ops())
      for (const Value *v : op->inputs)
        if (v) ++uses[v];
    std::vector<Op *> attentions;
    for (const auto &op : g.ops())
      if (op->kind == kind::Attention && !packedQkv(*op)) attentions.push_back(op.get());
    bool changed = false;
    for (Op *a : attentions) {
      Value *q = a->input(0), *k = a->input(1), *v = a->input(2);
      if (q == k || q == v || k == v) continue;
      Op *lin[3] = {packableLinear(g, q, uses), packableLinear(g, k, uses), packableLinear(g, v, uses)};
      if (!lin[0] || !lin[1] || !lin[2]) continue;
      Value *x = lin[0]->input(0);
      bool biases = lin[0]->input(2) != nullptr, same = true;
      for (Op *l : lin) {
        DType wt = constantOf(lin[0]->input(1))->dtype();
        same = same && l->input(0) == x && (l->input(2) != nullptr) == biases &&
               constantOf(l->input(1))->dtype() == wt &&
               (!biases || constantOf(l->input(2))->dtype() == wt) &&
               constantOf(l->input(1))->dim(0) == constantOf(lin[0]->input(1))->dim(0);
      }
      if (!same) continue;
      std::vector<Value *> ws, bs;
      std::vector<int64_t> widths;
      for (Op *l : lin) {
        ws.push_back(l->input(1));
        widths.push_back(constantOf(ws.back())->dim(1));
        if (biases) bs.push_back(l->input(2));
      }
      auto constant = [&](const Tensor &t, const std::string &hint) {
        return g.addOp("Constant", {}, {{"value", t}}, {{hint, t.type()}}, a)->output();
      };
      std::vector<Value *> operands = {x, constant(concatenated(g, ws, 1, a), q->name + ".qkv_weight")};
      if (biases) operands.push_back(constant(concatenated(g, bs, 0, a), q->name + ".qkv_bias"));
      TensorType packedType = q->type;
      if (packedType.ranked) packedType.dims.back() = Dim(widths[0] + widths[1] + widths[2]);
      Op *product = g.addOp("Linear", operands, {}, {{q->name + ".qkv", packedType}}, a);
      std::vector<Value *> inputs = a->inputs;
      inputs[0] = product->output();
      inputs[1] = inputs[2] = nullptr;
      std::map<std::string, Attribute> attrs = a->attrs;
      attrs["packed"] = widths;
      std::string name = a->output()->name;  // the result keeps its name
      Op *packed = g.addOp("Attention", inputs, attrs, {{name + ".packed", a->output()->type}}, a);
      g.replaceAllUsesWith(a->output(), packed->output());
      g.eraseOps({a});
      if (packed->output()->name != name) g.rename(packed->output(), name);
      changed = true;
    }
    if (changed) g.eraseDeadOps();
    return changed;
  }
};

}  // namespace

std::unique_ptr<Pass> createPackQkvPass() {
  return std::make_unique<PackQkvPass>();
}

}  // namespace etac
