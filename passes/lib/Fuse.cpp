// The fusion passes: each replaces one building block of the exported model
// by one etac op (ir/lib/ops/Etac.cpp). fuse-linear and fuse-swiglu match op
// trees (Pattern.h); the norms and activations are matched by their algebra
// (Algebra.h), whatever the order of the products, Mul by a reciprocal or
// Div, Sqrt or Pow(., 0.5), where the constants sit and same-type casts:
//   fuse-rmsnorm   x * (mean(x^2, -1) + eps)^-1/2 (* weight[D]) (* c)
//                  (mean: ReduceMean, or ReduceSum * 1/D)
//   fuse-layernorm c * (mean(c^2, -1) + eps)^-1/2 (* weight) (+ bias), c = x - mean(x, -1),
//                  into ONNX LayerNormalization (axis -1)
//   fuse-gelu      0.5 x (1 + erf(x / sqrt 2)) and 0.5 x (1 + tanh(sqrt(2/pi) (x + 0.044715 x^3)))
//   fuse-silu      x * sigmoid(a x) or x / (1 + exp(-a x)): SiLU {alpha = a} (QuickGELU: a = 1.702)
//   fuse-softmax   exp(x - m) / sum(exp(x - m), a) (m constant along a, or absent): Softmax {axis = a}
//   fuse-linear    MatMul(x, W[K,N] constant) (+ b[N] constant); Gemm (transB or not) likewise
//   fuse-epilogue  GELU(Linear(...)) and SiLU(Linear(...)): Linear {activation}; Add(Linear(...), r)
//                  and Add(SwiGLU(...), r), r of the sum's type: the product with residual r (a
//                  lowering pass, after form-blocks has seen the blocks: the kernel applies both to
//                  the output block)
//   fuse-swiglu    Linear(SiLU(Linear(x, Wg)) * Linear(x, Wu), Wd), after fuse-linear and fuse-silu;
//                  also with gate and up two column blocks of one Linear(x, W) (fused gate_up_proj)
// A norm without a weight gets a weight of ones; a constant factor folds
// into a constant weight.
#include <algorithm>
#include <cmath>
#include <functional>
#include <set>
#include <tuple>

#include "Algebra.h"
#include "Pattern.h"
#include "Values.h"
#include "etac/ir/OpKinds.h"
#include "etac/ir/Outline.h"
#include "etac/passes/Pass.h"

namespace etac {

namespace {

using namespace pattern;

class FusePass : public Pass {
 public:
  // The rewrites are made per graph: some builders add constants to it.
  using Rewrites = std::function<std::vector<Rewrite>(Graph &)>;
  // toFixpoint: sweep until nothing changes, for rewrites that enable each
  // other (an activation fused into a Linear lets the Add after it fuse).
  FusePass(std::string name, std::string description, Rewrites rewrites, std::vector<std::string> needs = {},
           std::vector<std::string> establishes = {}, bool toFixpoint = false)
      : name_(std::move(name)),
        description_(std::move(description)),
        rewrites_(std::move(rewrites)),
        needs_(std::move(needs)),
        establishes_(std::move(establishes)),
        toFixpoint_(toFixpoint) {}
  std::string name() const override { return name_; }
  std::string description() const override { return description_; }
  std::vector<std::string> needs() const override { return needs_; }
  std::vector<std::string> establishes() const override { return establishes_; }
  bool run(Graph &g) override {
    bool changed = false;
    do {
      if (applyRewrites(g, rewrites_(g)) == 0) break;
      changed = true;
    } while (toFixpoint_);
    return changed;
  }

 private:
  std::string name_, description_;
  Rewrites rewrites_;
  std::vector<std::string> needs_, establishes_;
  bool toFixpoint_ = false;
};

// The replacement `kind` with the captured values `names` as operands.
std::function<std::optional<Replacement>(const Match &)> replaceBy(
    std::string kind, std::vector<std::string> names, std::map<std::string, Attribute> attrs = {}) {
  return [=](const Match &m) -> std::optional<Replacement> {
    Replacement r{kind, {}, attrs};
    for (const std::string &n : names) r.inputs.push_back(m.value(n));
    return r;
  };
}

bool floatValue(const Value &v) {
  return isFloat(v.type.dtype);
}

// ---- fuse-linear ----

// Gemm(x, W, c) with alpha = beta = 1 and no transA, as torch exports a 2-D
// nn.Linear (transB = 1): Linear(x, W or W^T, c), the transposed weight a
// new constant.
std::optional<Replacement> linearOfGemm(Graph &g, const Match &m) {
  const Op &gemm = *m.root;
  if (gemm.getFloat("alpha", 1.0) != 1.0 || gemm.getFloat("beta", 1.0) != 1.0 ||
      gemm.getInt("transA", 0) != 0)
    return std::nullopt;
  const Tensor &w = m.tensor("W");
  if (w.dtype() != DType::F32 || w.isPlaceholder()) return std::nullopt;
  Value *weight = m.value("W");
  if (gemm.getInt("transB", 0) != 0) {
    int64_t n = w.dim(0), k = w.dim(1);
    Tensor t(DType::F32, {k, n});
    for (int64_t i = 0; i < n; ++i)
      for (int64_t j = 0; j < k; ++j) t.data<float>()[j * n + i] = w.data<float>()[i * k + j];
    weight = g.addOp("Constant", {}, {{"value", t}}, {{weight->name + ".t", t.type()}}, m.root)->output();
  }
  Replacement r{"Linear", {m.value("x"), weight}, {}};
  if (m.values.count("b")) r.inputs.push_back(m.value("b"));
  return r;
}

std::vector<Rewrite> linearRewrites(Graph &g) {
  P x = any("x", floatValue);
  P w = constant("W", [](const Tensor &t) { return t.rank() == 2; });
  P b = constant("b", [](const Tensor &t) { return t.rank() == 1; });
  auto gemm = [&g](const Match &m) { return linearOfGemm(g, m); };
  return {{op("Add", {op("MatMul", {x, w}), b}), replaceBy("Linear", {"x", "W", "b"})},
          {op("MatMul", {x, w}), replaceBy("Linear", {"x", "W"})},
          {op("Gemm", {x, w, b}), gemm},
          {op("Gemm", {x, w}), gemm}};
}

// ---- the norms and activations, matched by their algebra (Algebra.h) ----
//
// Each rewrite anchors on the outermost Mul/Div/Add of a candidate and
// reads the whole expression in multiplicative normal form, so the order of
// the products, Div vs Mul by a reciprocal, sqrt vs Pow(., 0.5), casts to the
// same type and where the constants sit do not matter. The candidates for
// the normalised input x are taken from the graph (the operand of the square,
// of the erf/tanh/sigmoid argument); the form then has to come out exactly.

using algebra::ProductForm;

// ReduceMean over the last axis only, keeping it.
bool meanOverLastAxis(const Op &o) {
  const Value *in = o.input(0);
  if (!in || !in->type.ranked || o.getInt("keepdims", 1) != 1 || !o.hasAttr("axes")) return false;
  std::vector<int64_t> axes = o.getInts("axes");
  int64_t last = static_cast<int64_t>(in->type.rank()) - 1;
  return axes.size() == 1 && (axes[0] == -1 || axes[0] == last);
}

ProductForm divide(ProductForm a, const ProductForm &b) {
  a.coef /= b.coef;
  for (const auto &[base, e] : b.factors) {
    double &slot = a.factors[base];
    slot -= e;
    if (slot == 0) a.factors.erase(base);
  }
  return a;
}

// The operands of v's producer and v itself: where x may be in f(x).
std::vector<Value *> candidates(Value *v) {
  std::vector<Value *> r{v};
  if (v->producer)
    for (Value *in : v->producer->inputs)
      if (in && !algebra::scalarConstant(in)) r.push_back(in);
  return r;
}

// pf(v) == c * pf(x) with no other factor: c.
std::optional<double> multipleOf(Value *v, Value *x) {
  ProductForm q = divide(algebra::productForm(v), algebra::productForm(x));
  if (!q.factors.empty() || !(q.coef != 0)) return std::nullopt;
  return q.coef;
}

bool isOp(const Value *v, const char *kind) {
  return v && v->producer && v->producer->kind == kind && v->resultIndex == 0;
}

// mean(z) over the last axis (ReduceMean, or ReduceSum times 1/N): z.
Value *meanOverLast(Value *m) {
  if (isOp(m, "ReduceMean") && meanOverLastAxis(*m->producer)) return m->producer->input(0);
  ProductForm f = algebra::productForm(m);
  if (f.factors.size() != 1 || f.factors.begin()->second != 1) return nullptr;
  Value *s = f.factors.begin()->first;
  if (!isOp(s, "ReduceSum") || s->producer->getInt("keepdims", 1) != 1) return nullptr;
  const Op &sum = *s->producer;
  std::vector<int64_t> axes;
  if (sum.hasAttr("axes"))
    axes = sum.getInts("axes");
  else if (const Value *a = sum.input(1); a && a->producer && a->producer->kind == kind::Constant)
    axes = a->producer->getTensor("value").toInts();
  const Value *in = sum.input(0);
  if (!in->type.ranked || axes.size() != 1) return nullptr;
  int64_t last = static_cast<int64_t>(in->type.rank()) - 1;
  const Dim &n = in->type.dims.back();
  if ((axes[0] != -1 && axes[0] != last) || !n.isConstant() || !algebra::near(f.coef * n.value(), 1))
    return nullptr;
  return sum.input(0);
}

// x such that z == x^2 (x*x, Pow(x, 2), ...).
Value *squareRoot(Value *z) {
  for (Value *x : candidates(z)) {
    ProductForm px = algebra::productForm(x);
    ProductForm q = divide(divide(algebra::productForm(z), px), px);
    if (q.factors.empty() && algebra::near(q.coef, 1) && !px.factors.empty()) return x;
  }
  return nullptr;
}

// The normaliser of a norm: a factor s^-1/2 of `f` with s = mean(z) (+ eps),
// eps a non-negative constant; (s, z, eps).
struct Normaliser {
  Value *s, *z;
  double eps;
};
std::vector<Normaliser> normalisers(const ProductForm &f) {
  std::vector<Normaliser> r;
  for (const auto &[base, e] : f.factors) {
    if (e != -0.5) continue;
    Value *mean = base;
    double eps = 0;
    if (auto pc = algebra::plusConstant(base)) std::tie(mean, eps) = *pc;
    if (eps < 0) continue;
    if (Value *z = meanOverLast(mean)) r.push_back({base, z, eps});
  }
  return r;
}

// What is left of a norm's form once x and the normaliser are divided out:
// nothing (weight 1) or one rank-1 weight, times a constant that folds into a
// constant weight. Returns the weight (nullptr: ones) or nullopt.
std::optional<Value *> normWeight(Graph &g, ProductForm rest, const Value &x, Op *before) {
  if (rest.factors.size() > 1) return std::nullopt;
  const Dim &d = x.type.dims.back();
  Value *w = nullptr;
  if (!rest.factors.empty()) {
    auto [base, e] = *rest.factors.begin();
    if (e != 1 || !base->type.ranked || base->type.rank() != 1 || base->type.dtype != x.type.dtype ||
        base->type.dims[0] != d)
      return std::nullopt;
    w = base;
  }
  if (algebra::near(rest.coef, 1) && w) return w;
  // A constant scale (or no weight at all): a new weight constant.
  if (!d.isConstant() || x.type.dtype != DType::F32) return std::nullopt;
  const Tensor *wt = constantOf(w);
  if (w && !wt) return std::nullopt;
  Tensor t(DType::F32, {d.value()});
  for (int64_t i = 0; i < d.value(); ++i)
    t.data<float>()[i] = static_cast<float>(rest.coef * (wt ? wt->getDouble(i) : 1.0));
  return g.addOp("Constant", {}, {{"value", t}}, {{x.name + ".norm_weight", t.type()}}, before)->output();
}

P anyBinary(const char *kind) {
  return op(kind, {any(), any()});
}

// Whether the ops that compute `root` from the replacement's operands are
// read by nothing else (and are not graph outputs), so that the fused op
// replaces them all rather than recomputing a part that must stay: the
// algebraic matches' counterpart of Pattern.h's side-use rule.
bool noSideUses(const Graph &g, const Op &root, const Replacement &r) {
  std::vector<Value *> entries;
  for (Value *v : r.inputs)
    if (v) entries.push_back(v);
  std::vector<Op *> cone = opsBetween(g, entries, {root.output()});
  std::set<const Op *> inside(cone.begin(), cone.end());
  for (const Op *o : cone) {
    if (o == &root) continue;
    for (const Value *v : o->outputs)
      if (g.isGraphOutput(v)) return false;
  }
  for (const auto &o : g.ops()) {
    if (inside.count(o.get())) continue;
    for (const Value *in : o->inputs)
      if (in && in->producer && in->producer != &root && inside.count(in->producer)) return false;
  }
  return true;
}

// A rewrite anchored on any binary op of `kind` whose replacement `build`
// finds by the algebra, and which subsumes what it replaces.
Rewrite algebraic(Graph &g, const char *kind,
                  std::function<std::optional<Replacement>(const Match &)> build) {
  return {anyBinary(kind), [&g, build](const Match &m) -> std::optional<Replacement> {
            std::optional<Replacement> r = build(m);
            if (r && !noSideUses(g, *m.root, *r)) return std::nullopt;
            return r;
          }};
}

// x - mean(x) over the last axis: x.
Value *centred(Value *c) {
  if (!isOp(c, "Sub")) return nullptr;
  Value *x = c->producer->input(0), *mu = c->producer->input(1);
  return meanOverLast(mu) == x ? x : nullptr;
}

std::vector<Rewrite> rmsNormRewrites(Graph &g) {
  auto build = [&g](const Match &m) -> std::optional<Replacement> {
    Value *root = m.root->output();
    ProductForm f = algebra::productForm(root);
    for (const Normaliser &n : normalisers(f)) {
      Value *x = squareRoot(n.z);
      if (!x || f.exponent(x) != 1 || f.exponent(n.s) != -0.5) continue;
      if (centred(x)) continue;  // x - mean(x): a layer norm, left to fuse-layernorm
      ProductForm rest = divide(f, algebra::productForm(x));
      rest.factors.erase(n.s);
      auto w = normWeight(g, rest, *x, m.root);
      if (!w) continue;
      return Replacement{"RMSNorm", {x, *w}, {{"epsilon", n.eps}}};
    }
    return std::nullopt;
  };
  return {algebraic(g, "Mul", build), algebraic(g, "Div", build)};
}

std::vector<Rewrite> layerNormRewrites(Graph &g) {
  auto build = [&g](const Match &m) -> std::optional<Replacement> {
    Value *root = m.root->output(), *y = root, *bias = nullptr;
    if (m.root->kind == kind::Add) {
      for (int side = 0; side < 2 && !bias; ++side) {
        Value *b = m.root->input(side);
        if (b->type.ranked && b->type.rank() == 1 && !algebra::scalarConstant(b)) {
          bias = b;
          y = m.root->input(1 - side);
        }
      }
      if (!bias) return std::nullopt;
    }
    ProductForm f = algebra::productForm(y);
    for (const Normaliser &n : normalisers(f)) {
      Value *c = squareRoot(n.z);
      Value *x = c ? centred(c) : nullptr;
      if (!x || f.exponent(c) != 1) continue;
      ProductForm rest = divide(f, algebra::productForm(c));
      rest.factors.erase(n.s);
      if (bias && (bias->type.dims[0] != x->type.dims.back() || bias->type.dtype != x->type.dtype)) continue;
      auto w = normWeight(g, rest, *x, m.root);
      if (!w) continue;
      Replacement r{"LayerNormalization", {x, *w}, {{"axis", int64_t{-1}}, {"epsilon", n.eps}}};
      if (bias) r.inputs.push_back(bias);
      return r;
    }
    return std::nullopt;
  };
  return {algebraic(g, "Add", build), algebraic(g, "Mul", build), algebraic(g, "Div", build)};
}

// ---- fuse-gelu ----

// 0.5 * x * (1 + erf(x / sqrt 2)) and 0.5 * x * (1 + tanh(sqrt(2/pi) * (x + 0.044715 x^3))).
std::optional<Replacement> geluOf(const Match &m) {
  ProductForm f = algebra::productForm(m.root->output());
  if (!algebra::near(f.coef, 0.5) || f.factors.size() != 2) return std::nullopt;
  for (const auto &[a, e] : f.factors) {
    auto pc = algebra::plusConstant(a);
    if (e != 1 || !pc || !algebra::near(pc->second, 1)) continue;
    Value *inner = pc->first;
    const char *approx = isOp(inner, "Erf") ? "none" : isOp(inner, "Tanh") ? "tanh" : nullptr;
    if (!approx) continue;
    Value *arg = inner->producer->input(0);
    std::vector<Value *> xs;
    if (std::string(approx) == "none") {
      xs = candidates(arg);
    } else {
      // arg = sqrt(2/pi) * (x + 0.044715 x^3): the sum is the one factor of arg.
      ProductForm af = algebra::productForm(arg);
      if (af.factors.size() != 1 || af.factors.begin()->second != 1 ||
          !algebra::near(af.coef, std::sqrt(2 / M_PI)))
        continue;
      Value *sum = af.factors.begin()->first;
      if (!isOp(sum, "Add")) continue;
      for (int side = 0; side < 2; ++side) {
        Value *x = sum->producer->input(side), *cube = sum->producer->input(1 - side);
        ProductForm c = divide(algebra::productForm(cube), algebra::productForm(x));
        c = divide(c, algebra::productForm(x));
        c = divide(c, algebra::productForm(x));
        if (c.factors.empty() && algebra::near(c.coef, 0.044715)) xs.push_back(x);
      }
    }
    for (Value *x : xs) {
      if (std::string(approx) == "none") {
        auto k = multipleOf(arg, x);
        if (!k || !algebra::near(*k, 1 / std::sqrt(2.0))) continue;
      }
      ProductForm rest = divide(f, algebra::productForm(x));
      if (rest.factors.size() == 1 && rest.factors.count(a) && rest.factors.at(a) == 1)
        return Replacement{"GELU", {x}, {{"approximate", std::string(approx)}}};
    }
  }
  return std::nullopt;
}

std::vector<Rewrite> geluRewrites(Graph &g) {
  return {algebraic(g, "Mul", geluOf), algebraic(g, "Div", geluOf)};
}

// ---- fuse-silu ----

// x * sigmoid(alpha x) (SiLU, alpha 1; QuickGELU, alpha 1.702), also written
// x / (1 + exp(-alpha x)).
std::optional<Replacement> siluOf(const Match &m) {
  ProductForm f = algebra::productForm(m.root->output());
  for (const auto &[s, e] : f.factors) {
    Value *arg = nullptr;
    double sign = 1;
    if (e == 1 && isOp(s, "Sigmoid")) {
      arg = s->producer->input(0);
    } else if (e == -1) {
      auto pc = algebra::plusConstant(s);
      if (!pc || !algebra::near(pc->second, 1) || !isOp(pc->first, "Exp")) continue;
      arg = pc->first->producer->input(0);
      sign = -1;
    }
    if (!arg) continue;
    std::vector<Value *> xs = candidates(arg);
    if (isOp(arg, "Neg")) {
      std::vector<Value *> more = candidates(arg->producer->input(0));
      xs.insert(xs.end(), more.begin(), more.end());
    }
    for (Value *x : xs) {
      auto alpha = multipleOf(arg, x);
      if (!alpha || !(sign * *alpha > 0)) continue;
      ProductForm rest = divide(f, algebra::productForm(x));
      rest.factors.erase(s);
      if (!rest.factors.empty() || !algebra::near(rest.coef, 1)) continue;
      double a = sign * *alpha;
      std::map<std::string, Attribute> attrs;
      if (!algebra::near(a, 1, 1e-7)) attrs["alpha"] = a;
      return Replacement{"SiLU", {x}, attrs};
    }
  }
  return std::nullopt;
}

std::vector<Rewrite> siluRewrites(Graph &g) {
  return {algebraic(g, "Mul", siluOf), algebraic(g, "Div", siluOf)};
}

// ---- fuse-softmax ----
//
// Softmax written out: e = exp(t), e / sum(e, axis a, keepdims), with t = x
// or t = x - m for an m constant along a (its dim there is 1: amax(x, a),
// any other per-row value, a scalar). exp(x_j - m) / sum_k exp(x_k - m) =
// exp(x_j) / sum_k exp(x_k), so both are Softmax(x) {axis = a}, which
// subtracts the row max itself (never less stable than the written form).
// A shift that is not provably constant along a stays inside: Softmax(t).

// The one axis a ReduceSum with keepdims reduces (its axes operand: the
// importer gives older opsets' attribute as one), as a non-negative index.
std::optional<int64_t> keptSumAxis(const Op &sum) {
  const TensorType &in = sum.input(0)->type;
  if (!in.ranked || sum.getInt("keepdims", 1) != 1 || sum.inputs.size() < 2) return std::nullopt;
  std::optional<std::vector<int64_t>> axes = constInts(sum.input(1));
  int64_t r = static_cast<int64_t>(in.rank());
  if (!axes || axes->size() != 1 || (*axes)[0] < -r || (*axes)[0] >= r) return std::nullopt;
  return (*axes)[0] < 0 ? (*axes)[0] + r : (*axes)[0];
}

std::optional<Replacement> softmaxOfExp(const Match &m) {
  std::optional<int64_t> axis = keptSumAxis(*m.capturedOp("sum"));
  Value *t = m.value("t");
  if (!axis || !isFloat(t->type.dtype) || m.root->output()->type != t->type) return std::nullopt;
  Value *x = t;
  const Op *sub = t->producer;
  if (sub && sub->kind == kind::Sub && sub->input(0)->type == t->type) {
    // m broadcasts against x (aligned from the right) with dim 1 on the axis.
    const TensorType &mt = sub->input(1)->type;
    int64_t r = static_cast<int64_t>(t->type.rank()), at = *axis - (r - static_cast<int64_t>(mt.rank()));
    if (mt.ranked && (at < 0 || mt.dims[at] == Dim(1))) x = sub->input(0);
  }
  return Replacement{"Softmax", {x}, {{"axis", *axis}}};
}

std::vector<Rewrite> softmaxRewrites(Graph &) {
  P e = op("Exp", {any("t")}, "e");
  return {{op("Div", {e, op("ReduceSum", {e, any()}, "sum")}), softmaxOfExp}};
}

// ---- fuse-swiglu ----

// The columns [start, end) that `slice` keeps of the last axis (n wide) of
// its operand, if it is a constant, unit-step Slice of that axis alone.
std::optional<std::pair<int64_t, int64_t>> columnBlock(const Op &slice, int64_t n) {
  auto st = constInts(slice.input(1)), en = constInts(slice.input(2)),
       ax = slice.inputs.size() > 3 ? constInts(slice.input(3)) : std::nullopt;
  int64_t rank = slice.input(0)->type.ranked ? static_cast<int64_t>(slice.input(0)->type.rank()) : -1;
  if (!st || !en || !ax || st->size() != 1 || en->size() != 1 || ax->size() != 1 || rank < 1)
    return std::nullopt;
  if ((*ax)[0] != -1 && (*ax)[0] != rank - 1) return std::nullopt;
  if (slice.inputs.size() > 4 && slice.input(4) && constInts(slice.input(4)) != std::vector<int64_t>{1})
    return std::nullopt;
  auto clamp = [n](int64_t i) { return std::min(std::max(i < 0 ? i + n : i, int64_t{0}), n); };
  int64_t a = clamp((*st)[0]), b = clamp((*en)[0]);
  if (a >= b) return std::nullopt;
  return std::make_pair(a, b);
}

// SwiGLU whose gate and up are column blocks of one product (Phi-3's
// gate_up_proj, then chunk(2)): Slice(x @ W)[.., a:b] = x @ W[:, a:b], so the
// blocks of the constant W are the gate and up weights.
std::optional<Replacement> swigluOfColumnBlocks(Graph &g, const Match &m) {
  const Tensor &w = m.tensor("Wgu");
  if (w.dtype() != DType::F32 || w.isPlaceholder()) return std::nullopt;
  int64_t k = w.dim(0), n = w.dim(1);
  Value *parts[2];
  const char *names[2] = {"gate", "up"};
  for (int i = 0; i < 2; ++i) {
    auto cols = columnBlock(*m.capturedOp(names[i]), n);
    if (!cols) return std::nullopt;
    auto [a, b] = *cols;
    Tensor t(DType::F32, {k, b - a});
    for (int64_t r = 0; r < k; ++r)
      for (int64_t c = a; c < b; ++c) t.data<float>()[r * (b - a) + c - a] = w.data<float>()[r * n + c];
    parts[i] =
        g.addOp("Constant", {}, {{"value", t}}, {{m.value("Wgu")->name + "." + names[i], t.type()}}, m.root)
            ->output();
  }
  return Replacement{"SwiGLU", {m.value("x"), parts[0], parts[1], m.value("Wd")}, {}};
}

std::vector<Rewrite> swigluRewrites(Graph &g) {
  P x = any("x");
  auto unitSiLU = [](const Op &o) { return o.getFloat("alpha", 1.0) == 1.0; };
  P silu = op("SiLU", {op("Linear", {x, any("Wg")})}, "", unitSiLU);
  P h = op("Mul", {silu, op("Linear", {x, any("Wu")})});
  P gu = op("Linear", {x, constant("Wgu", [](const Tensor &t) { return t.rank() == 2; })}, "gu");
  auto block = [&](const char *name) {
    return oneOf(
        {op("Slice", {gu, any(), any(), any()}, name), op("Slice", {gu, any(), any(), any(), any()}, name)});
  };
  P hBlocks = op("Mul", {op("SiLU", {block("gate")}, "", unitSiLU), block("up")});
  return {{op("Linear", {h, any("Wd")}), replaceBy("SwiGLU", {"x", "Wg", "Wu", "Wd"})},
          {op("Linear", {hBlocks, any("Wd")}), [&g](const Match &m) { return swigluOfColumnBlocks(g, m); }}};
}

// ---- epilogues: an activation of a Linear's result, and a residual added
// to a Linear's or SwiGLU's, computed on the output block (the product's
// value must have no other reader: Pattern.h). ----
std::vector<Rewrite> epilogueRewrites(Graph &) {
  auto plain = [](const Op &o) { return o.getString("activation", "").empty(); };
  P lin = oneOf({op("Linear", {any("x"), any("W"), any("b")}, "linear", plain),
                 op("Linear", {any("x"), any("W")}, "linear", plain)});
  auto fused = [](const std::string &act) {
    return [act](const Match &m) -> std::optional<Replacement> {
      Replacement r{"Linear", {m.value("x"), m.value("W")}, {{"activation", act}}};
      if (m.values.count("b")) r.inputs.push_back(m.value("b"));
      const Op &a = *m.root;
      if (act == "GELU") r.attrs["approximate"] = a.getString("approximate", "none");
      if (act == "SiLU" && a.hasAttr("alpha")) r.attrs["alpha"] = a.getFloat("alpha", 1.0);
      return r;
    };
  };
  // The residual: Add(product, r) with r of the sum's type. No check here:
  // the op's shape function refuses a residual that broadcasts
  // (requireResidual), so typesAgree drops such a replacement. A product
  // with a residual already has one operand more, so neither the patterns
  // above nor these match it again.
  auto residual = [](const char *kind, size_t at) {
    return [kind, at](const Match &m) -> std::optional<Replacement> {
      const Op &p = *m.capturedOp("product");
      Replacement out{kind, p.inputs, p.attrs};
      out.inputs.resize(at, nullptr);  // absent optional operands (Linear's bias) before it
      out.inputs.push_back(m.value("r"));
      return out;
    };
  };
  P linear = oneOf({op("Linear", {any(), any(), any()}, "product"), op("Linear", {any(), any()}, "product")});
  P swiglu = op("SwiGLU", {any(), any(), any(), any()}, "product");
  return {{op("GELU", {lin}), fused("GELU")},
          {op("SiLU", {lin}), fused("SiLU")},
          {op("Add", {linear, any("r")}), residual("Linear", 3)},
          {op("Add", {swiglu, any("r")}), residual("SwiGLU", 4)}};
}

}  // namespace

std::unique_ptr<Pass> createFuseEpiloguePass() {
  return std::make_unique<FusePass>("fuse-epilogue",
                                    "Fuse GELU or SiLU of a Linear's result into the Linear (activation), "
                                    "and a residual Add into the Linear or SwiGLU before it",
                                    epilogueRewrites, std::vector<std::string>{}, std::vector<std::string>{},
                                    /*toFixpoint=*/true);
}

std::unique_ptr<Pass> createFuseLinearPass() {
  return std::make_unique<FusePass>(
      "fuse-linear", "Fuse MatMul by a constant [in, out] weight (+ bias) into Linear", linearRewrites,
      std::vector<std::string>{}, std::vector<std::string>{"linear-fused"});
}
std::unique_ptr<Pass> createFuseRMSNormPass() {
  return std::make_unique<FusePass>(
      "fuse-rmsnorm", "Fuse x / sqrt(mean(x^2, -1) + eps) * weight into RMSNorm", rmsNormRewrites);
}
std::unique_ptr<Pass> createFuseLayerNormPass() {
  return std::make_unique<FusePass>(
      "fuse-layernorm", "Fuse the decomposed layer norm over the last axis into LayerNormalization",
      layerNormRewrites);
}
std::unique_ptr<Pass> createFuseGELUPass() {
  return std::make_unique<FusePass>("fuse-gelu", "Fuse the erf and tanh forms of GELU into GELU",
                                    geluRewrites);
}
std::unique_ptr<Pass> createFuseSiLUPass() {
  return std::make_unique<FusePass>("fuse-silu", "Fuse x * Sigmoid(x) into SiLU", siluRewrites,
                                    std::vector<std::string>{}, std::vector<std::string>{"silu-fused"});
}
std::unique_ptr<Pass> createFuseSoftmaxPass() {
  return std::make_unique<FusePass>("fuse-softmax",
                                    "Fuse a written-out softmax, exp(x - m) / sum(exp(x - m)), into Softmax",
                                    softmaxRewrites);
}
std::unique_ptr<Pass> createFuseSwiGLUPass() {
  return std::make_unique<FusePass>("fuse-swiglu",
                                    "Fuse the LLaMA MLP (Linear, SiLU, Mul, Linear) into SwiGLU",
                                    swigluRewrites, std::vector<std::string>{"linear-fused", "silu-fused"});
}

}  // namespace etac
