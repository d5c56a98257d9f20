// The attention fusions (Pattern.h), after fuse-linear:
//   fuse-rope       x*cos(e) + concat(-x[d/2:], x[:d/2])*sin(e), e = concat(f, f),
//                   f = float(pos)[:, None] * inv_freq  ->  RotaryEmbedding(x, pos, inv_freq)
//   fuse-attention  head split, (RoPE,) q k^T, scale, (mask,) softmax(-1), @ v, head merge
//                   ->  Attention(q, k, v, mask?, pos?, inv_freq?), causal masks -> causal=1
// cos, sin and the mask are computed once and read by every layer, so they are
// leaves of the patterns, checked by the build callbacks; they die with the
// last layer fused.
#include <cmath>
#include <limits>

#include "Pattern.h"
#include "etac/passes/Pass.h"

namespace etac {

namespace {

using namespace pattern;

// The producer of v if it is an op of `kind` (result 0), else null.
const Op *producedBy(const Value *v, const char *kind) {
  return v && v->producer && v->producer->kind == kind && v->resultIndex == 0 ? v->producer : nullptr;
}

const Tensor *constantOf(const Value *v) {
  const Op *c = producedBy(v, "Constant");
  return c ? &c->getTensor("value") : nullptr;
}

// The integer elements of a constant operand, or nullopt.
std::optional<std::vector<int64_t>> constInts(const Value *v) {
  const Tensor *t = constantOf(v);
  if (!t || isFloat(t->dtype())) return std::nullopt;
  return t->toInts();
}

bool constIntsAre(const Value *v, const std::vector<int64_t> &want) { return constInts(v) == want; }

int64_t rankOf(const Value &v) { return v.type.ranked ? static_cast<int64_t>(v.type.rank()) : -1; }

// An axis attribute (or the axes of an Unsqueeze operand) naming the last of
// `rank` axes.
bool isLastAxis(int64_t axis, int64_t rank) { return rank > 0 && (axis == -1 || axis == rank - 1); }

std::function<bool(const Op &)> permIs(std::vector<int64_t> perm) {
  return [perm](const Op &o) { return o.hasAttr("perm") && o.getInts("perm") == perm; };
}

bool concatOnLastAxis(const Op &o) { return isLastAxis(o.getInt("axis"), rankOf(*o.output())); }

// ---- fuse-rope ----

// A Slice of x by constant starts/ends/axes(/steps): [start, end) of the last axis, step 1.
std::optional<std::pair<int64_t, int64_t>> lastAxisSlice(const Op &s) {
  if (s.inputs.size() < 4) return std::nullopt;
  auto st = constInts(s.input(1)), en = constInts(s.input(2)), ax = constInts(s.input(3));
  if (!st || !en || !ax || st->size() != 1 || en->size() != 1 || ax->size() != 1) return std::nullopt;
  if (!isLastAxis((*ax)[0], rankOf(*s.input(0)))) return std::nullopt;
  if (s.inputs.size() > 4 && !constIntsAre(s.input(4), {1})) return std::nullopt;
  return std::make_pair((*st)[0], (*en)[0]);
}

P slice(const P &x, const std::string &name) {
  P c = any("", [](const Value &v) { return constantOf(&v) != nullptr; });
  return oneOf({op("Slice", {x, c, c, c}, name), op("Slice", {x, c, c, c, c}, name)});
}

// e = Concat(f, f, -1), f = Mul(Unsqueeze(Cast(pos), [1]), inv_freq): pos and inv_freq.
std::optional<std::pair<Value *, Value *>> ropeAngles(const Value *e) {
  const Op *cat = producedBy(e, "Concat");
  if (!cat || cat->inputs.size() != 2 || cat->input(0) != cat->input(1) || !concatOnLastAxis(*cat)) return std::nullopt;
  const Op *mul = producedBy(cat->input(0), "Mul");
  if (!mul) return std::nullopt;
  for (int side = 0; side < 2; ++side) {
    const Op *unsq = producedBy(mul->input(side), "Unsqueeze");
    Value *invFreq = mul->input(1 - side);
    if (!unsq || !(constIntsAre(unsq->input(1), {1}) || constIntsAre(unsq->input(1), {-1}))) continue;
    const Op *cast = producedBy(unsq->input(0), "Cast");
    if (!cast || cast->output()->type.dtype != DType::F32) continue;
    Value *pos = cast->input(0);
    if (pos->type.dtype != DType::I64 || rankOf(*pos) != 1 || invFreq->type.dtype != DType::F32) continue;
    return std::make_pair(pos, invFreq);
  }
  return std::nullopt;
}

std::vector<Rewrite> ropeRewrites() {
  P x = any("x", [](const Value &v) { return v.type.dtype == DType::F32 && rankOf(v) >= 2; });
  P rot = op("Concat", {op("Neg", {slice(x, "hi")}), slice(x, "lo")}, "", concatOnLastAxis);
  P root = op("Add", {op("Mul", {x, any("cos")}), op("Mul", {rot, any("sin")})});
  return {{root, [](const Match &m) -> std::optional<Replacement> {
             const Value *x = m.value("x");
             const Dim &d = x->type.dims.back();
             if (!d.isConstant() || d.value() % 2) return std::nullopt;
             int64_t half = d.value() / 2;
             auto hi = lastAxisSlice(*m.capturedOp("hi")), lo = lastAxisSlice(*m.capturedOp("lo"));
             if (!hi || !lo || hi->first != half || hi->second < d.value() || lo->first != 0 || lo->second != half)
               return std::nullopt;
             const Op *cos = producedBy(m.value("cos"), "Cos"), *sin = producedBy(m.value("sin"), "Sin");
             if (!cos || !sin || cos->input(0) != sin->input(0)) return std::nullopt;
             auto angles = ropeAngles(cos->input(0));
             if (!angles) return std::nullopt;
             return Replacement{"RotaryEmbedding", {m.value("x"), angles->first, angles->second}, {}};
           }}};
}

// ---- fuse-attention ----

// 0, 1, ..., n-1 as i64[n]: Range(0, n, 1) or Positions.
bool isIota(const Value *r) {
  if (producedBy(r, "Positions")) return true;
  const Op *range = producedBy(r, "Range");
  return range && constIntsAre(range->input(0), {0}) && constIntsAre(range->input(2), {1});
}

// Unsqueeze(r, [axis]) of an iota: the iota.
const Value *iotaUnsqueezedAt(const Value *v, int64_t axis) {
  const Op *u = producedBy(v, "Unsqueeze");
  if (!u || u->inputs.size() != 2 || !isIota(u->input(0))) return nullptr;
  return constIntsAre(u->input(1), {axis}) || constIntsAre(u->input(1), {axis - 2}) ? u->input(0) : nullptr;
}

// Whether every element [.., i, j] of a constant is `above` for j > i and
// `below` otherwise (any leading dims 1).
bool isTriangular(const Tensor &t, double above, double below) {
  if (t.rank() < 2) return false;
  for (size_t i = 0; i + 2 < t.rank(); ++i)
    if (t.dim(i) != 1) return false;
  int64_t rows = t.dim(t.rank() - 2), cols = t.dim(t.rank() - 1);
  for (int64_t i = 0; i < rows; ++i)
    for (int64_t j = 0; j < cols; ++j)
      if (t.getDouble(i * cols + j) != (j > i ? above : below)) return false;
  return true;
}

// A bool [n, n] that is true exactly where key j > query i.
bool isFutureCondition(const Value *c) {
  if (const Tensor *t = constantOf(c)) return t->dtype() == DType::Bool && isTriangular(*t, 1, 0);
  if (const Op *cast = producedBy(c, "Cast")) c = cast->input(0);  // Trilu's 0/1 as bool
  if (const Op *tri = producedBy(c, "Trilu")) {
    const Tensor *ones = constantOf(tri->input(0));
    bool allOnes = ones && ones->numel() > 0;
    for (int64_t i = 0; allOnes && i < ones->numel(); ++i) allOnes = ones->getDouble(i) == 1;
    return allOnes && tri->getInt("upper", 1) == 1 && tri->inputs.size() == 2 && constIntsAre(tri->input(1), {1});
  }
  for (const char *kind : {"Greater", "Less"}) {
    const Op *cmp = producedBy(c, kind);
    if (!cmp) continue;
    // Greater(r[None, :], r[:, None]) or Less(r[:, None], r[None, :]).
    int col = std::string(kind) == "Greater" ? 0 : 1;
    const Value *a = iotaUnsqueezedAt(cmp->input(col), 0), *b = iotaUnsqueezedAt(cmp->input(1 - col), 1);
    if (a && a == b) return true;
  }
  return false;
}

bool isZeros(const Value *v) {
  const Tensor *t = constantOf(v);
  if (const Op *cos = producedBy(v, "ConstantOfShape"))
    t = cos->hasAttr("value") ? &cos->getTensor("value") : nullptr;
  if (!t || t->numel() == 0) return false;
  for (int64_t i = 0; i < t->numel(); ++i)
    if (t->getDouble(i) != 0) return false;
  return true;
}

bool isMinusInf(const Value *v) {
  const Tensor *t = constantOf(v);
  return t && t->numel() == 1 && isFloat(t->dtype()) && t->getDouble(0) == -INFINITY;
}

// An additive causal mask: Where(future, -inf, 0) or a constant triu(-inf, 1).
bool isCausalMask(const Value *m) {
  if (const Tensor *t = constantOf(m)) return isFloat(t->dtype()) && isTriangular(*t, -INFINITY, 0);
  const Op *w = producedBy(m, "Where");
  return w && isFutureCondition(w->input(0)) && isMinusInf(w->input(1)) && isZeros(w->input(2));
}

// [.., n, n] with n the scores' query and key length.
bool squareAs(const Value *mask, const Value &scores) {
  const TensorType &m = mask->type, &s = scores.type;
  if (!m.ranked || !s.ranked || m.rank() < 2 || s.rank() != 4) return false;
  const Dim &lq = s.dims[2], &lk = s.dims[3];
  return lq == lk && m.dims[m.rank() - 2] == lq && m.dims[m.rank() - 1] == lk;
}

// Transpose(Reshape(x, [B, L, H, d]), [0, 2, 1, 3]); the Reshape is captured as name.split.
P heads(const std::string &name) {
  return op("Transpose", {op("Reshape", {any(name), any()}, name + ".split")}, "", permIs({0, 2, 1, 3}));
}

// The heads H and size d of a split [B, L, H*d] -> [B, L, H, d], or nullopt.
std::optional<std::pair<int64_t, Dim>> splitOf(const Value &in, const Value &out) {
  const TensorType &a = in.type, &b = out.type;
  if (!a.ranked || !b.ranked || a.rank() != 3 || b.rank() != 4 || !b.dims[2].isConstant()) return std::nullopt;
  if (a.dims[0] != b.dims[0] || a.dims[1] != b.dims[1] || a.dims[2] != Dim(b.dims[2].value()) * b.dims[3])
    return std::nullopt;
  return std::make_pair(b.dims[2].value(), b.dims[3]);
}

class FuseAttentionPass : public Pass {
 public:
  std::string name() const override { return "fuse-attention"; }
  std::string description() const override {
    return "Fuse multi-head attention (head split, RoPE, q k^T, scale, mask, softmax, @ v, merge) into Attention";
  }
  std::vector<std::string> establishes() const override { return {"attention-fused"}; }
  bool run(Graph &g) override { return applyRewrites(g, rewrites(g)) > 0; }

 private:
  static std::vector<Rewrite> rewrites(Graph &g) {
    std::vector<Rewrite> r;
    for (bool rope : {true, false}) r.push_back({pattern(rope), [&g](const Match &m) { return build(g, m); }});
    return r;
  }

  static P pattern(bool rope) {
    P scalarConst = any("", [](const Value &v) {
      const Tensor *t = constantOf(&v);
      return t && t->numel() == 1 && isFloat(t->dtype());
    });
    P q, kT;
    if (rope) {
      P pos = any("pos"), invFreq = any("inv_freq");
      q = op("RotaryEmbedding", {heads("q"), pos, invFreq});
      kT = op("Transpose", {op("RotaryEmbedding", {heads("k"), pos, invFreq})}, "", permIs({0, 1, 3, 2}));
    } else {
      // The decoder's learned queries fold to constant heads [B, H, Lq, d].
      q = oneOf({heads("q"), any("qheads", [](const Value &v) { return constantOf(&v) && rankOf(v) == 4; })});
      kT = oneOf({op("Transpose", {heads("k")}, "", permIs({0, 1, 3, 2})),
                  op("Transpose", {op("Reshape", {any("k"), any()}, "k.split")}, "", permIs({0, 2, 3, 1}))});
    }
    q = oneOf({op("Mul", {q, scalarConst}, "qscale"), q});
    P s = op("MatMul", {q, kT}, "scores");
    P scaled = oneOf({op("Div", {s, scalarConst}, "div"), op("Mul", {s, scalarConst}, "mul"), s});
    P masked = oneOf({op("Add", {scaled, any("mask")}),
                      op("Where", {any("future"), any("", [](const Value &v) { return isMinusInf(&v); }), scaled}),
                      scaled});
    P probs = op("Softmax", {masked}, "", [](const Op &o) { return isLastAxis(o.getInt("axis", -1), 4); });
    P out = op("MatMul", {probs, heads("v")});
    return op("Reshape", {op("Transpose", {out}, "", permIs({0, 2, 1, 3})), any()});
  }

  // The scalar constant operand of a captured Mul or Div (the second, unless
  // only the first is one: Mul commutes).
  static double scalarOperand(const Op &o) {
    const Tensor *t = constantOf(o.input(1));
    if (!t || t->numel() != 1) t = constantOf(o.input(0));
    return t->getDouble(0);
  }

  static std::optional<Replacement> build(Graph &g, const Match &m) {
    auto has = [&](const char *n) { return m.values.count(n) != 0; };
    // Heads and head sizes of q, k and v agree.
    auto v = splitOf(*m.value("v"), *m.value("v.split"));
    auto k = splitOf(*m.value("k"), *m.value("k.split"));
    if (!v || !k || k->first != v->first) return std::nullopt;
    int64_t h = v->first;
    Value *q = nullptr;
    if (has("qheads")) {
      const TensorType &t = m.value("qheads")->type;
      if (t.dims[1] != Dim(h) || t.dims[3] != k->second) return std::nullopt;
      q = mergedHeads(g, m.value("qheads"), m.root);
    } else {
      auto qs = splitOf(*m.value("q"), *m.value("q.split"));
      if (!qs || qs->first != h || qs->second != k->second) return std::nullopt;
      q = m.value("q");
    }
    const Value *scores = m.value("scores");
    double scale = 1;
    if (has("div")) scale /= scalarOperand(*m.capturedOp("div"));
    if (has("mul")) scale *= scalarOperand(*m.capturedOp("mul"));
    if (has("qscale")) scale *= scalarOperand(*m.capturedOp("qscale"));
    Replacement r{"Attention", {q, m.value("k"), m.value("v")}, {{"heads", h}, {"scale", scale}, {"causal", int64_t{0}}}};
    if (has("future")) {
      if (!isFutureCondition(m.value("future")) || !squareAs(m.value("future"), *scores)) return std::nullopt;
      r.attrs["causal"] = int64_t{1};
    } else if (has("mask")) {
      Value *mask = m.value("mask");
      if (isCausalMask(mask) && squareAs(mask, *scores)) r.attrs["causal"] = int64_t{1};
      else r.inputs.push_back(mask);
    }
    if (has("pos")) {
      if (r.inputs.size() == 3) r.inputs.push_back(nullptr);
      r.inputs.push_back(m.value("pos"));
      r.inputs.push_back(m.value("inv_freq"));
    }
    return r;
  }

  // Constant heads [B, H, L, d] as the [B, L, H*d] that Attention reads: a new
  // constant placed before `before`.
  static Value *mergedHeads(Graph &g, const Value *headsValue, const Op *before) {
    const Tensor &t = *constantOf(headsValue);
    int64_t b = t.dim(0), h = t.dim(1), l = t.dim(2), d = t.dim(3);
    Tensor out(t.dtype(), {b, l, h * d});
    size_t es = dtypeSize(t.dtype());
    const char *src = static_cast<const char *>(t.raw());
    char *dst = static_cast<char *>(out.raw());
    for (int64_t ib = 0; ib < b; ++ib)
      for (int64_t ih = 0; ih < h; ++ih)
        for (int64_t il = 0; il < l; ++il)
          std::memcpy(dst + (((ib * l + il) * h + ih) * d) * es, src + (((ib * h + ih) * l + il) * d) * es, d * es);
    Op *c = g.addOp("Constant", {}, {{"value", out}}, {{headsValue->name + ".merged", out.type()}}, before);
    return c->output();
  }
};

}  // namespace

std::unique_ptr<Pass> createFuseRoPEPass() {
  struct RoPEPass : Pass {
    std::string name() const override { return "fuse-rope"; }
    std::string description() const override {
      return "Fuse the rotate-half RoPE (x*cos + rotate_half(x)*sin of pos*inv_freq) into RotaryEmbedding";
    }
    bool run(Graph &g) override { return applyRewrites(g, ropeRewrites()) > 0; }
  };
  return std::make_unique<RoPEPass>();
}

std::unique_ptr<Pass> createFuseAttentionPass() { return std::make_unique<FuseAttentionPass>(); }

}  // namespace etac
