// fold-norm-scale (a lowering pass, after pack-qkv): a norm's scale vector,
// and a LayerNormalization's bias, folded into the constant weights of the
// products that read the norm's result.
//
//   RMSNorm(x, g) W                 = RMSNorm(x, 1) (diag(g) W)
//   (n(x) * gamma + beta) W + b     = n(x) (diag(gamma) W) + (beta W + b)
//
// for a Linear's W [D, N] (its activation and residual act on the sum, so
// they stay as they are) and a SwiGLU's gate and up weights (no bias to take
// beta: a LayerNormalization with a bias is left alone there). The algebra
// is exact; the rounding moves from every activation to the weights, once,
// at compile time. The norm keeps a scale of ones and no bias, which its
// kernel does not multiply by (Norm.cpp).
//
// Only where every reader of the norm's result reads it as that operand 0
// (never as a residual or a weight) and the result is not a graph output:
// each reader then computes the same function of x as before.
#include "EvalConstants.h"
#include "etac/ir/OpKinds.h"
#include "etac/passes/Pass.h"

namespace etac {

namespace {

// A constant of rank 1 (D or 1 elements) of dtype `dt`, with real data.
const Tensor *vectorConstant(const Value *v, DType dt, int64_t d) {
  const Tensor *t = constantOf(v);
  if (!t || t->isPlaceholder() || t->dtype() != dt || t->rank() != 1) return nullptr;
  return t->dim(0) == d || t->dim(0) == 1 ? t : nullptr;
}

// A constant [D, N] weight of dtype `dt`, with real data.
const Tensor *weightConstant(const Value *v, DType dt, int64_t d) {
  const Tensor *t = constantOf(v);
  if (!t || t->isPlaceholder() || t->dtype() != dt || t->rank() != 2 || t->dim(0) != d) return nullptr;
  return t;
}

class FoldNormScalePass : public Pass {
 public:
  std::string name() const override { return "fold-norm-scale"; }
  std::string description() const override {
    return "Fold a norm's scale (and a LayerNormalization's bias) into the weights of the products that "
           "read it";
  }
  bool run(Graph &g) override {
    std::map<const Value *, std::vector<Op *>> readers;
    for (const auto &op : g.ops())
      for (const Value *v : op->inputs)
        if (v && (readers[v].empty() || readers[v].back() != op.get())) readers[v].push_back(op.get());
    std::vector<Op *> norms;
    for (const auto &op : g.ops())
      if (op->kind == kind::RMSNorm || op->kind == kind::LayerNormalization) norms.push_back(op.get());
    bool changed = false;
    for (Op *n : norms) changed |= fold(g, n, readers[n->output()]);
    if (changed) g.eraseDeadOps();
    return changed;
  }

 private:
  bool fold(Graph &g, Op *n, const std::vector<Op *> &users) {
    Value *y = n->output();
    const TensorType &xt = n->input(0)->type;
    if (n->outputs.size() != 1 || g.isGraphOutput(y) || users.empty() || !xt.ranked || xt.rank() < 1)
      return false;
    const Dim &last = xt.dims.back();
    if (!last.isConstant()) return false;
    const int64_t d = last.value();
    const DType dt = xt.dtype;
    bool layer = n->kind == kind::LayerNormalization;
    if (layer) {
      int64_t axis = n->getInt("axis", -1);
      if (axis != -1 && axis != static_cast<int64_t>(xt.rank()) - 1) return false;
    }
    const Tensor *scale = vectorConstant(n->input(1), dt, d);
    // A bias of [1] would broadcast; it is taken only as D values (beta W).
    const Tensor *beta = layer && n->input(2) ? vectorConstant(n->input(2), dt, d) : nullptr;
    if (beta && beta->dim(0) != d) return false;
    if (!scale || (layer && n->input(2) && !beta)) return false;
    if (beta && beta->allEqual(0.0)) beta = nullptr;
    if (scale->allEqual(1.0) && !beta) return false;  // nothing to fold
    // Every reader takes y as operand 0 only, with constant weights to fold into.
    for (const Op *u : users) {
      for (size_t i = 1; i < u->inputs.size(); ++i)
        if (u->inputs[i] == y) return false;
      if (u->input(0) != y) return false;
      if (u->kind == kind::Linear) {
        if (!weightConstant(u->input(1), dt, d)) return false;
        if (beta && u->input(2) && !vectorConstant(u->input(2), dt, constantOf(u->input(1))->dim(1)))
          return false;
      } else if (u->kind == kind::SwiGLU) {
        if (beta || !weightConstant(u->input(1), dt, d) || !weightConstant(u->input(2), dt, d)) return false;
      } else {
        return false;
      }
    }
    auto constant = [&](const Tensor &t, const std::string &hint, const Op *before) {
      return g.addOp("Constant", {}, {{"value", t}}, {{hint, t.type()}}, before)->output();
    };
    // beta W + b first (with the weights as they are), then diag(g) W: W's
    // rows times g, by the evaluator's broadcasting Mul.
    Tensor column = scale->reshaped({scale->dim(0), 1});
    std::map<const Value *, Value *> scaled;  // readers sharing a W share its scaled copy
    for (Op *u : users) {
      if (beta) {
        // The Linear of beta as one row.
        std::vector<Tensor> operands = {beta->reshaped({1, beta->dim(0)}), *constantOf(u->input(1))};
        if (const Tensor *b = constantOf(u->input(2))) operands.push_back(*b);
        Tensor shifted = evaluateOnConstants(g, "Linear", operands, {}, u);
        std::string hint = (u->input(2) ? u->input(2)->name : u->output()->name) + ".norm_bias";
        if (u->inputs.size() < 3) u->inputs.resize(3, nullptr);
        u->inputs[2] = constant(shifted.reshaped({shifted.numel()}), hint, u);
      }
      size_t weights = u->kind == kind::SwiGLU ? 2 : 1;
      for (size_t i = 1; i <= weights; ++i) {
        Value *w = u->inputs[i], *&s = scaled[w];
        if (!s)
          s = constant(evaluateOnConstants(g, "Mul", {*constantOf(w), column}, {}, u), w->name + ".scaled",
                       u);
        u->inputs[i] = s;
      }
    }
    int64_t k = scale->dim(0);
    Tensor ones =
        Tensor::fromVector(DType::F64, {k}, std::vector<double>(static_cast<size_t>(k), 1.0)).castTo(dt);
    n->inputs[1] = constant(ones, y->name + ".unit_scale", n);
    if (layer && n->inputs.size() > 2) n->inputs.resize(2);
    return true;
  }
};

}  // namespace

std::unique_ptr<Pass> createFoldNormScalePass() {
  return std::make_unique<FoldNormScalePass>();
}

}  // namespace etac
