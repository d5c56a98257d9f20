// FLOPs and sizes per op; see CostModel.h for the conventions.
#include "etac/passes/CostModel.h"

#include <algorithm>
#include <functional>
#include <set>

#include "etac/ir/Error.h"

namespace etac {

namespace {

using Shape = std::vector<int64_t>;

Shape concreteShape(const Op &op, const Value &v, const SymbolBindings &dims) {
  if (!v.type.ranked) fail(op.describe(), ": '", v.name, "' has no rank; analyze needs static types");
  Shape s;
  for (const Dim &d : v.type.dims) {
    std::optional<int64_t> n = d.evaluate(dims);
    if (!n) {
      std::string what = d.isUnknown() ? "an unknown dim" : "dim '" + d.str() + "'";
      fail(op.describe(), ": '", v.name, "' has ", what, "; give its symbols with --dim NAME=N");
    }
    s.push_back(*n);
  }
  return s;
}

double numel(const Shape &s) {
  double n = 1;
  for (int64_t d : s) n *= static_cast<double>(d);
  return n;
}

// What a cost rule sees: the concrete shapes of the op's operands (empty for
// absent ones) and results.
struct Shapes {
  std::vector<Shape> in, out;
  bool has(size_t i) const { return i < in.size() && !in[i].empty(); }
};

using Rule = std::function<OpCost(const Op &, const Shapes &)>;

OpCost perOutputElement(double f, const Shapes &s) {
  return {f * numel(s.out.at(0)), 0};
}

OpCost product(double m, double k, double n) {
  return {2 * m * k * n, m * k * n};
}

// Attention(q, k, v, mask?, positions?, inv_freq?): QK^T and PV over the full
// score matrix, softmax, and RoPE on q and k when positions are given.
OpCost attention(const Op &op, const Shapes &s) {
  const Shape &q = s.in.at(0), &k = s.in.at(1), &v = s.in.at(2);
  double b = static_cast<double>(q[0]), lq = static_cast<double>(q[1]), lk = static_cast<double>(k[1]);
  double heads = static_cast<double>(op.getInt("heads"));
  double dk = static_cast<double>(q[2]) / heads, dv = static_cast<double>(v[2]) / heads;
  OpCost c = product(b * heads * lq, dk, lk);
  OpCost pv = product(b * heads * lq, lk, dv);
  c.flops += pv.flops + 5 * b * heads * lq * lk;
  c.macs += pv.macs;
  if (s.has(3)) c.flops += b * heads * lq * lk;        // additive mask
  if (s.has(4)) c.flops += 3 * (numel(q) + numel(k));  // rotate and add
  return c;
}

// Visual and text positions of an ILSA op over L positions: the visual
// segments' capacity (what the layout holds; at a second ILSA layer fewer are
// present, so this is an upper bound) and the rest.
std::pair<double, double> visualAndText(const Op &op, double L) {
  double v = 0;
  std::vector<int64_t> segs = op.getInts("visual_segments");
  for (size_t i = 1; i < segs.size(); i += 3) v += static_cast<double>(segs[i]);
  if (op.hasAttr("visual"))
    v = static_cast<double>(op.getInt("visual"));  // the tokens present (etac/ir/Ilsa.h)
  v = std::min(v, L);
  return {v, L - v};
}

// ILSAScore's anchor rows are data-dependent: counted as every text position
// (an upper bound).
OpCost ilsaScore(const Op &op, const Shape &q, double text) {
  double L = static_cast<double>(q[1]), heads = static_cast<double>(op.getInt("heads"));
  OpCost c = product(text, static_cast<double>(q[2]), L);  // anchors x keys, all heads
  c.flops += 5 * heads * text * L;
  return c;
}

const std::map<std::string, Rule> &rules() {
  static const std::map<std::string, Rule> table = [] {
    std::map<std::string, Rule> t;
    // Data movement and shape ops: no arithmetic.
    for (const char *k : {"Constant",        "Identity",  "Reshape",  "Transpose",
                          "Concat",          "Slice",     "Gather",   "GatherElements",
                          "GatherND",        "Shape",     "Size",     "Squeeze",
                          "Unsqueeze",       "Flatten",   "Expand",   "Tile",
                          "Split",           "Cast",      "CastLike", "ConstantOfShape",
                          "Range",           "Positions", "Pad",      "DepthToSpace",
                          "SpaceToDepth",    "EyeLike",   "Trilu",    "Dropout",
                          "ScatterElements", "ScatterND", "OneHot"})
      t[k] = [](const Op &, const Shapes &) { return OpCost{}; };
    // One FLOP per output element.
    for (const char *k :
         {"Add",   "Sub",         "Mul",         "Div",       "Pow",       "Neg",      "Abs",
          "Sqrt",  "Reciprocal",  "Exp",         "Log",       "Sin",       "Cos",      "Tan",
          "Tanh",  "Erf",         "Sigmoid",     "Relu",      "LeakyRelu", "Elu",      "Selu",
          "Celu",  "PRelu",       "HardSigmoid", "HardSwish", "Softplus",  "Softsign", "ThresholdedRelu",
          "Sign",  "Floor",       "Ceil",        "Round",     "Max",       "Min",      "Mean",
          "Sum",   "Mod",         "Clip",        "Where",     "Equal",     "Greater",  "GreaterOrEqual",
          "Less",  "LessOrEqual", "And",         "Or",        "Xor",       "Not",      "IsNaN",
          "IsInf", "BitShift",    "Acos",        "Acosh",     "Asin",      "Asinh",    "Atan",
          "Atanh", "Cosh",        "Sinh"})
      t[k] = [](const Op &, const Shapes &s) { return perOutputElement(1, s); };
    t["GELU"] = [](const Op &, const Shapes &s) { return perOutputElement(8, s); };
    t["SiLU"] = [](const Op &, const Shapes &s) { return perOutputElement(4, s); };
    t["RMSNorm"] = [](const Op &, const Shapes &s) { return perOutputElement(4, s); };
    t["LayerNormalization"] = [](const Op &, const Shapes &s) { return perOutputElement(8, s); };
    t["Softmax"] = [](const Op &, const Shapes &s) { return perOutputElement(5, s); };
    t["LogSoftmax"] = [](const Op &, const Shapes &s) { return perOutputElement(5, s); };
    t["RotaryEmbedding"] = [](const Op &, const Shapes &s) { return perOutputElement(3, s); };
    // Reductions: one FLOP per input element.
    for (const char *k :
         {"ReduceMean", "ReduceSum", "ReduceMax", "ReduceMin", "ReduceProd", "ReduceSumSquare", "ReduceL1",
          "ReduceL2", "ReduceLogSum", "ReduceLogSumExp", "ArgMax", "ArgMin", "CumSum"})
      t[k] = [](const Op &, const Shapes &s) { return OpCost{numel(s.in.at(0)), 0}; };
    // Matrix products.
    t["Linear"] = [](const Op &, const Shapes &s) {
      const Shape &x = s.in.at(0), &w = s.in.at(1);
      OpCost c =
          product(numel(x) / static_cast<double>(w[0]), static_cast<double>(w[0]), static_cast<double>(w[1]));
      if (s.has(2)) c.flops += numel(s.out.at(0));
      return c;
    };
    t["MatMul"] = [](const Op &, const Shapes &s) {
      const Shape &a = s.in.at(0), &out = s.out.at(0);
      double k = static_cast<double>(a.back());
      return product(numel(out) / static_cast<double>(out.back()), k, static_cast<double>(out.back()));
    };
    t["Gemm"] = [](const Op &op, const Shapes &s) {
      const Shape &a = s.in.at(0), &out = s.out.at(0);
      double k = static_cast<double>(op.getInt("transA", 0) ? a[0] : a[1]);
      OpCost c = product(static_cast<double>(out[0]), k, static_cast<double>(out[1]));
      if (s.has(2)) c.flops += numel(out);
      return c;
    };
    t["Conv"] = [](const Op &, const Shapes &s) {
      const Shape &w = s.in.at(1), &out = s.out.at(0);
      double window = numel(w) / static_cast<double>(w[0]);  // Cin/group * kernel
      OpCost c = product(numel(out), window, 1);
      if (s.has(2)) c.flops += numel(out);
      return c;
    };
    t["SwiGLU"] = [](const Op &, const Shapes &s) {
      const Shape &x = s.in.at(0), &wg = s.in.at(1);
      double m = numel(x) / static_cast<double>(wg[0]), d = static_cast<double>(wg[0]),
             f = static_cast<double>(wg[1]);
      OpCost c = product(m, d, 3 * f);  // gate, up and down: 3 * m*d*f multiply-adds
      c.flops += 5 * m * f;             // SiLU and the gating product
      return c;
    };
    t["Attention"] = attention;
    // ILSA (upper bounds where the work depends on the data, see above).
    t["ILSAAnchors"] = [](const Op &op, const Shapes &s) {
      const Shape &h = s.in.at(0);
      auto [v, text] = visualAndText(op, static_cast<double>(h[1]));
      OpCost c = product(v, static_cast<double>(h[2]), text);
      c.flops += 5 * v * text + v;
      return c;
    };
    t["ILSAScore"] = [](const Op &op, const Shapes &s) {
      return ilsaScore(op, s.in.at(0), static_cast<double>(s.in.at(0)[1]));
    };
    t["ILSAAttention"] = [](const Op &op, const Shapes &s) {
      Shapes a{{s.in.at(0), s.in.at(1), s.in.at(2), {}, s.in.at(3), s.in.at(4)}, {s.out.at(0)}};
      OpCost c = attention(op, a);
      // The anchors are text positions: ILSAAnchors' layout gives how many.
      const Value *anchors = op.input(5);
      double L = static_cast<double>(s.in.at(0)[1]), text = L;
      if (anchors->producer && anchors->producer->kind == "ILSAAnchors")
        text = visualAndText(*anchors->producer, L).second;
      OpCost sc = ilsaScore(op, s.in.at(0), text);
      c.flops += sc.flops;
      c.macs += sc.macs;
      return c;
    };
    t["ILSAProbeScore"] = [](const Op &op, const Shapes &s) {
      const Shape &q = s.in.at(0);
      double L = static_cast<double>(q[1]), heads = static_cast<double>(op.getInt("heads"));
      OpCost c = product(1, static_cast<double>(q[2]), L);
      c.flops += 5 * heads * L + 6 * static_cast<double>(q[2]) * (L + 1);
      return c;
    };
    t["ILSASelect"] = [](const Op &op,
                         const Shapes &s) {  // diversity: normalise, per-view sums, dot products
      const Shape &h = s.in.at(1);
      double v = static_cast<double>(op.getInt("visual"));
      return OpCost{4 * v * static_cast<double>(h[2]), 0};
    };
    return t;
  }();
  return table;
}

}  // namespace

bool opCost(const Op &op, const SymbolBindings &dims, OpCost &cost) {
  auto it = rules().find(op.kind);
  if (it == rules().end()) return false;
  Shapes s;
  for (const Value *v : op.inputs) s.in.push_back(v ? concreteShape(op, *v, dims) : Shape{});
  for (const Value *v : op.outputs) s.out.push_back(concreteShape(op, *v, dims));
  cost = it->second(op, s);
  return true;
}

namespace {

void add(OpCost &to, const OpCost &c) {
  to.flops += c.flops;
  to.macs += c.macs;
}

// `block` names the top-level block an op belongs to ("llm.layer[3]");
// nested blocks (the TFM's temporal blocks) count toward their outer block.
void walk(const Graph &g, const SymbolBindings &dims, const std::string &block, CostReport &r) {
  for (const auto &opPtr : g.ops()) {
    const Op &op = *opPtr;
    if (op.kind == "Constant") continue;
    if (op.kind == "Block") {  // its results are its body's values
      std::string name =
          block.empty() ? op.getString("block", "") + "[" + std::to_string(op.getInt("index")) + "]" : block;
      walk(*op.regions.at(0), dims, name, r);
      continue;
    }
    for (const Value *v : op.outputs) {
      double bytes = numel(concreteShape(op, *v, dims)) * static_cast<double>(dtypeSize(v->type.dtype));
      r.activationBytes += bytes;
      r.largestActivationBytes = std::max(r.largestActivationBytes, bytes);
    }
    ++r.ops;
    OpCost c;
    if (!opCost(op, dims, c)) {
      ++r.uncounted[op.kind];
      continue;
    }
    std::string where = block.empty() ? "(outside blocks)" : block;
    add(r.byKind[op.kind], c);
    if (!r.byBlock.count(where)) r.blockOrder.push_back(where);
    add(r.byBlock[where], c);
    r.flops += c.flops;
    r.macs += c.macs;
  }
}

}  // namespace

CostReport analyzeCost(const Graph &g, const SymbolBindings &dims) {
  CostReport r;
  walk(g, dims, "", r);
  ParameterCount p = countParameters(g);
  r.parameters = p.elements;
  r.parameterBytes = p.bytes;
  return r;
}

ParameterCount countParameters(const Graph &g) {
  ParameterCount p;
  walkOps(g, [&](const Op &op) {
    if (op.kind != "Constant") return;
    const Tensor &t = op.getTensor("value");
    if (!isFloat(t.dtype())) return;
    p.elements += static_cast<double>(t.numel());
    p.bytes += static_cast<double>(t.numel() * dtypeSize(t.dtype()));
  });
  return p;
}

}  // namespace etac
