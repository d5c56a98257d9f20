// etac's own fused ops (family Etac), made by the fusion passes from the ONNX
// op trees they replace (passes/lib/Fuse*.cpp):
//   Linear(x, W, b?, r?)        x[..., K] @ W[K, N] (+ b[N]), then {activation}, then + r
//                               (r: a residual of the result's type, fuse-epilogue)
//   RMSNorm(x, weight) {epsilon} x / sqrt(mean(x^2, -1) + epsilon) * weight[D]
//   GELU(x) {approximate}       x * Phi(x), "none" (erf) or "tanh"
//   SiLU(x) {alpha}             x * sigmoid(alpha * x); alpha 1 (default) is SiLU,
//                               1.702 is QuickGELU (CLIP)
//   SwiGLU(x, Wg, Wu, Wd, r?)   Linear(SiLU(Linear(x, Wg)) * Linear(x, Wu), Wd) (+ r)
//   RotaryEmbedding(x, pos, inv_freq) {interleaved}  rotate-half or GPT-J pairs
//   Attention(q, k, v, mask?, pos?, inv_freq?) {heads, scale, causal, kv_heads, interleaved}
//                               multi-head softmax(scale q k^T + mask) v, heads
//                               split from the last axis; optional RoPE on q, k;
//                               kv_heads < heads: grouped-query attention;
//                               {packed = [wq, wk, wv]}: q, k, v are column
//                               blocks of operand 0 (etac/ir/PackedQkv.h)
//   Positions(x) {axis}         0, 1, ..., x.dims[axis]-1 (i64)
// Weights are stored [in, out], as the ETA-VLA export does.
#include <string>
#include <vector>

#include "OpUtil.h"
#include "etac/ir/PackedQkv.h"
#include "etac/ir/Printer.h"

namespace etac {

std::optional<PackedQkv> packedQkv(const Op &op) {
  if (!op.attrs.count("packed")) return std::nullopt;
  std::vector<int64_t> w = op.getInts("packed");
  PackedQkv p;
  for (size_t i = 0; i < 3 && i < w.size(); ++i) {
    p.width[i] = w[i];
    p.offset[i] = i ? p.offset[i - 1] + p.width[i - 1] : 0;
  }
  return p;
}

size_t qkvOperand(const Op &op, int which) {
  return op.attrs.count("packed") ? 0 : static_cast<size_t>(which);
}

TensorType qkvType(const TensorType &t, const PackedQkv &p, int which) {
  TensorType r = t;
  if (r.ranked && r.rank() >= 1) r.dims.back() = Dim(p.width[which]);
  return r;
}

namespace ops {

OpCost attentionCost(const Op &op, const CostShapes &s) {
  std::vector<int64_t> q = s.in.at(qkvOperand(op, 0)), k = s.in.at(qkvOperand(op, 1)),
                       v = s.in.at(qkvOperand(op, 2));
  if (std::optional<PackedQkv> p = packedQkv(op))
    q.back() = p->width[0], k.back() = p->width[1], v.back() = p->width[2];
  double b = static_cast<double>(q[0]), lq = static_cast<double>(q[1]), lk = static_cast<double>(k[1]);
  double heads = static_cast<double>(op.getInt("heads")),
         kvHeads = static_cast<double>(op.getInt("kv_heads", op.getInt("heads")));
  // v holds kv_heads heads of dv (grouped-query attention: fewer than q's).
  double dk = static_cast<double>(q[2]) / heads, dv = static_cast<double>(v[2]) / kvHeads;
  OpCost c = productCost(b * heads * lq, dk, lk);
  OpCost pv = productCost(b * heads * lq, lk, dv);
  c.flops += pv.flops + 5 * b * heads * lq * lk;
  c.macs += pv.macs;
  if (s.has(3)) c.flops += b * heads * lq * lk;        // additive mask
  if (s.has(4)) c.flops += 3 * (numel(q) + numel(k));  // rotate and add
  return c;
}

}  // namespace ops

namespace {

using namespace ops;
using Dims = std::vector<Dim>;

void requireFloat(InferContext &c) {
  for (size_t i = 0; i < c.numInputs(); ++i)
    if (c.has(i) && !isFloat(c.in(i).dtype))
      c.error("operand " + std::to_string(i) + " must be floating-point, got " + c.in(i).str());
}

void requireRank(InferContext &c, size_t i, size_t rank, const char *what) {
  if (c.in(i).ranked && c.in(i).rank() != rank)
    c.error(std::string(what) + " must have rank " + std::to_string(rank) + ", got " + c.in(i).str());
}

// x[..., K] times a weight [K, N] (operand w): the dims [..., N].
Dims linearDims(InferContext &c, const Dims &x, size_t w, const char *what) {
  requireRank(c, w, 2, what);
  Dims out = x;
  if (!c.in(w).ranked) {
    out.back() = Dim::unknown();
    return out;
  }
  mergeDims(x.back(), c.in(w).dims[0], c, std::string("contracted dim of ") + what);
  out.back() = c.in(w).dims[1];
  return out;
}

void requireInput(InferContext &c) {
  requireSameDType(c);
  requireFloat(c);
  const TensorType &x = c.in(0);
  if (x.ranked && x.rank() == 0) c.error("operand 0 must not be a scalar");
}

void checkLinearActivation(InferContext &c);

// GELU's form, on the GELU op and on a Linear with activation GELU.
void checkApproximate(InferContext &c) {
  std::string a = c.op.getString("approximate", "none");
  if (a != "none" && a != "tanh") c.error("approximate must be \"none\" or \"tanh\", got \"" + a + "\"");
}

// The residual operand `i` of a fused product (fuse-epilogue): added to the
// result element by element, so it has the result's type exactly.
void requireResidual(InferContext &c, size_t i, const TensorType &result) {
  if (!c.has(i)) return;
  const TensorType &r = c.in(i);
  if (r.dtype != result.dtype)
    c.error(std::string("the residual must be ") + dtypeName(result.dtype) + ", got " + r.str());
  if (!r.ranked || !result.ranked) return;
  if (r.rank() != result.rank())
    c.error("the residual must have the result's shape " + result.str() + ", got " + r.str());
  for (size_t d = 0; d < r.rank(); ++d)
    mergeDims(result.dims[d], r.dims[d], c, "residual dim " + str(int64_t(d)));
}

void inferLinear(InferContext &c) {
  requireInput(c);
  checkLinearActivation(c);
  const TensorType &x = c.in(0);
  if (!x.ranked) {
    requireRank(c, 1, 2, "weight");
    return c.results.push_back(TensorType::unranked(x.dtype));
  }
  Dims dims = linearDims(c, x.dims, 1, "weight");
  if (c.has(2)) {
    requireRank(c, 2, 1, "bias");
    if (c.in(2).ranked) dims.back() = mergeDims(dims.back(), c.in(2).dims[0], c, "bias size");
  }
  requireResidual(c, 3, TensorType(x.dtype, dims));
  c.results.push_back(TensorType(x.dtype, dims));
}

// Linear's epilogue (fuse-epilogue): an activation applied to each output
// element, GELU {approximate} or SiLU {alpha}, with those ops' attributes.
void checkLinearActivation(InferContext &c) {
  std::string a = c.op.getString("activation", "");
  if (a.empty()) return;
  if (a != "GELU" && a != "SiLU") c.error("activation must be GELU or SiLU, got '" + a + "'");
  if (a == "GELU") checkApproximate(c);
}

void inferRMSNorm(InferContext &c) {
  requireInput(c);
  requireRank(c, 1, 1, "weight");
  if (c.op.getFloat("epsilon", 0.0) < 0) c.error("epsilon must not be negative");
  TensorType x = c.in(0);
  if (x.ranked && c.in(1).ranked) x.dims.back() = mergeDims(x.dims.back(), c.in(1).dims[0], c, "weight size");
  c.results.push_back(x);
}

void inferGELU(InferContext &c) {
  requireFloat(c);
  checkApproximate(c);
  c.results.push_back(c.in(0));
}

void inferSiLU(InferContext &c) {
  requireFloat(c);
  c.results.push_back(c.in(0));
}

void inferSwiGLU(InferContext &c) {
  requireInput(c);
  const TensorType &x = c.in(0);
  if (!x.ranked) {
    for (size_t i = 1; i < 4; ++i) requireRank(c, i, 2, "weight");
    return c.results.push_back(TensorType::unranked(x.dtype));
  }
  Dims gate = linearDims(c, x.dims, 1, "gate weight");
  Dims up = linearDims(c, x.dims, 2, "up weight");
  gate.back() = mergeDims(gate.back(), up.back(), c, "hidden size of gate and up weights");
  TensorType result(x.dtype, linearDims(c, gate, 3, "down weight"));
  requireResidual(c, 4, result);
  c.results.push_back(result);
}

// inv_freq f32[d/2] or [1, d/2] for heads of size d (an even dim).
void requireInvFreq(InferContext &c, size_t i, const Dim &d) {
  const TensorType &f = c.in(i);
  if (!isFloat(f.dtype)) c.error("inv_freq must be floating-point, got " + f.str());
  if (d.isConstant() && d.value() % 2) c.error("the rotated dim must be even, got " + d.str());
  if (!f.ranked) return;
  if (f.rank() == 2)
    mergeDims(f.dims[0], 1, c, "leading dim of inv_freq");
  else if (f.rank() != 1)
    c.error("inv_freq must have rank 1 or 2, got " + f.str());
  mergeDims(f.dims.back(), d.divExact(2), c, "inv_freq size (half the rotated dim)");
}

// interleaved: 0 rotates the halves (x[i], x[i + d/2]) by angle i, 1 the
// pairs (x[2i], x[2i+1]) (GPT-J).
void requireInterleaved(InferContext &c) {
  int64_t i = c.op.getInt("interleaved", 0);
  if (i != 0 && i != 1) c.error("interleaved must be 0 or 1, got " + str(i));
}

// positions i64[L].
void requirePositions(InferContext &c, size_t i, const Dim &len) {
  const TensorType &p = c.in(i);
  if (p.dtype != DType::I64) c.error("positions must be i64, got " + p.str());
  requireRank(c, i, 1, "positions");
  if (p.ranked) mergeDims(p.dims[0], len, c, "positions length");
}

void inferRotaryEmbedding(InferContext &c) {
  requireInterleaved(c);
  const TensorType &x = c.in(0);
  if (!isFloat(x.dtype)) c.error("x must be floating-point, got " + x.str());
  if (x.ranked && x.rank() < 2) c.error("x must have rank >= 2, got " + x.str());
  Dim len = x.ranked ? x.dims[x.rank() - 2] : Dim::unknown(), d = x.ranked ? x.dims.back() : Dim::unknown();
  requirePositions(c, 1, len);
  requireInvFreq(c, 2, d);
  result(c, x);
}

// q [B, Lq, H*dk], k [B, Lk, G*dk], v [B, Lk, G*dv] -> [B, Lq, H*dv], G =
// kv_heads dividing H: query head h reads k/v head h / (H / G) (grouped-query
// attention; G = H is multi-head attention).
void inferAttention(InferContext &c) {
  // Packed (pack-qkv): q, k, v are operand 0's column blocks.
  std::optional<PackedQkv> packed = packedQkv(c.op);
  if (packed) {
    std::vector<int64_t> w = c.op.getInts("packed");
    if (w.size() != 3 || w[0] < 1 || w[1] < 1 || w[2] < 1)
      c.error("packed must be three positive widths [q, k, v], got " + printAttribute(Attribute(w)));
    if (c.has(1) || c.has(2)) c.error("packed q, k, v are operand 0; operands 1 and 2 must be absent");
    if (c.in(0).ranked && !c.in(0).dims.empty() && c.in(0).dims.back() != Dim(w[0] + w[1] + w[2]))
      c.error("packed widths " + str(w[0]) + " + " + str(w[1]) + " + " + str(w[2]) +
              " do not add up to operand 0's last dim, " + c.in(0).dims.back().str());
  } else if (!c.has(1) || !c.has(2)) {
    c.error("k and v (operands 1 and 2) are required, unless q, k, v are packed in operand 0");
  }
  int64_t heads = c.op.getInt("heads");
  int64_t kvHeads = c.op.getInt("kv_heads", heads);
  int64_t causal = c.op.getInt("causal", 0);
  if (heads < 1) c.error("heads must be positive, got " + str(heads));
  if (kvHeads < 1 || heads % kvHeads)
    c.error("kv_heads must be positive and divide heads = " + str(heads) + ", got " + str(kvHeads));
  if (causal != 0 && causal != 1) c.error("causal must be 0 or 1, got " + str(causal));
  requireInterleaved(c);
  if (c.has(4) != c.has(5)) c.error("positions and inv_freq go together");
  requireSameDType(c, 0, 3);
  if (c.has(3)) requireSameDType(c, 0, 4);
  for (size_t i = 0; i < (packed ? 1 : 3); ++i) {
    if (!isFloat(c.in(i).dtype))
      c.error("operand " + str(i) + " must be floating-point, got " + c.in(i).str());
    requireRank(c, i, 3, packed ? "packed q, k, v" : i == 0 ? "q" : i == 1 ? "k" : "v");
  }
  const TensorType q = packed ? qkvType(c.in(0), *packed, 0) : c.in(0),
                   k = packed ? qkvType(c.in(0), *packed, 1) : c.in(1),
                   v = packed ? qkvType(c.in(0), *packed, 2) : c.in(2);
  if (!q.ranked || !k.ranked || !v.ranked) return result(c, TensorType::unranked(q.dtype));
  auto perHead = [&](const Dim &e, int64_t n, const char *what) {
    if (e.isConstant() && e.value() % n)
      c.error(std::string(what) + " size " + e.str() + " is not divisible by " + str(n) + " heads");
    return e.divExact(n);
  };
  Dim b = mergeDims(mergeDims(q.dims[0], k.dims[0], c, "batch of q and k"), v.dims[0], c, "batch of v");
  Dim lq = q.dims[1], lk = mergeDims(k.dims[1], v.dims[1], c, "key length of k and v");
  Dim dk = perHead(q.dims[2], heads, "q");
  if (kvHeads == heads)
    mergeDims(q.dims[2], k.dims[2], c, "feature size of q and k");
  else
    mergeDims(dk, perHead(k.dims[2], kvHeads, "k"), c, "head size of q and k (kv_heads)");
  Dim dv = perHead(v.dims[2], kvHeads, "v");
  Dim outWidth = kvHeads == heads ? v.dims[2] : dv * Dim(heads);
  if (causal || c.has(4)) lq = lk = mergeDims(lq, lk, c, "query and key lengths (causal or RoPE)");
  if (c.has(3) && c.in(3).ranked) {
    std::vector<Dim> full = {b, Dim(heads), lq, lk};
    if (c.in(3).rank() > 4) c.error("mask must have rank <= 4, got " + c.in(3).str());
    // Each mask dim (aligned from the right) is 1 or the full one.
    const std::vector<Dim> &m = c.in(3).dims;
    for (size_t i = 0; i < m.size(); ++i)
      if (m[i] != Dim(1)) mergeDims(m[i], full[4 - m.size() + i], c, "mask dim broadcast to [B, H, Lq, Lk]");
  }
  if (c.has(4)) {
    requirePositions(c, 4, lq);
    requireInvFreq(c, 5, dk);
  }
  result(c, TensorType(q.dtype, {b, lq, outWidth}));
}

void inferPositions(InferContext &c) {
  const TensorType &x = c.in(0);
  if (!x.ranked) return result(c, TensorType(DType::I64, {Dim::unknown()}));
  int64_t axis = normAxis(c, c.op.getInt("axis"), static_cast<int64_t>(x.rank()));
  Dim n = x.dims[axis];
  result(c, TensorType(DType::I64, {n}));
  if (n.isConstant() && n.value() <= kMaxShapeValueElements) {
    ShapeValue v;
    for (int64_t i = 0; i < n.value(); ++i) v.push_back(i);
    c.setResultValue(0, v);
  }
}

}  // namespace

void registerEtacOps(OpRegistry &r) {
  r.add({"Linear",
         2,
         4,
         1,
         1,
         {{"activation", AttrKind::String}, {"approximate", AttrKind::String}, {"alpha", AttrKind::Float}},
         inferLinear,
         "x[..., K] @ W[K, N] (+ b[N]): a linear layer, weights [in, out]; activation GELU {approximate} or "
         "SiLU {alpha} applied to the result, then the residual r (same type as the result) added "
         "(fuse-epilogue)"});
  r.add({"RMSNorm",
         2,
         2,
         1,
         1,
         {{"epsilon", AttrKind::Float, true}},
         inferRMSNorm,
         "x / sqrt(mean(x^2 over the last axis) + epsilon) * weight"});
  r.add({"GELU",
         1,
         1,
         1,
         1,
         {{"approximate", AttrKind::String}},
         inferGELU,
         "x * Phi(x), exact (erf, approximate \"none\") or by tanh (\"tanh\")"});
  r.add({"SiLU",
         1,
         1,
         1,
         1,
         {{"alpha", AttrKind::Float}},
         inferSiLU,
         "x * sigmoid(alpha * x), alpha 1 by default (1.702: QuickGELU)"});
  r.add({"SwiGLU",
         4,
         5,
         1,
         1,
         {},
         inferSwiGLU,
         "the LLaMA MLP: Linear(SiLU(Linear(x, Wgate)) * Linear(x, Wup), Wdown), no biases; a residual r "
         "(same type as the result) added (fuse-epilogue)"});
  r.add({"RotaryEmbedding",
         3,
         3,
         1,
         1,
         {{"interleaved", AttrKind::Int}},
         inferRotaryEmbedding,
         "RoPE of x[..., L, d] at positions[L]: x*cos(e) + rotate_half(x)*sin(e), e = concat(f, f), "
         "f = pos * inv_freq[d/2]; interleaved = 1: pairs (x[2i], x[2i+1]) rotated by f[i] (GPT-J)"});
  r.add({"Attention",
         1,  // k and v (operands 1 and 2) unless packed: inferAttention checks
         6,
         1,
         1,
         {{"heads", AttrKind::Int, true},
          {"scale", AttrKind::Float, true},
          {"causal", AttrKind::Int},
          {"kv_heads", AttrKind::Int},
          {"interleaved", AttrKind::Int},
          {"packed", AttrKind::Ints}},
         inferAttention,
         "multi-head softmax(scale * q k^T + mask) v over q[B,Lq,H*dk], k[B,Lk,G*dk], v[B,Lk,G*dv], "
         "G = kv_heads (default H; query head h reads kv head h / (H/G)); optional additive mask, causal, "
         "RoPE (positions, inv_freq; interleaved pairs if interleaved = 1) on q and k; packed = [wq, wk, "
         "wv]: q, k, v "
         "are the column blocks of operand 0, operands 1 and 2 absent (pack-qkv)"});
  r.add({"Positions",
         1,
         1,
         1,
         1,
         {{"axis", AttrKind::Int, true}},
         inferPositions,
         "i64 0, 1, ..., x.dims[axis]-1"});

  // Costs (etac/passes/CostModel.h).
  r.describe("GELU", kElementwise, perResultElement(8));
  r.describe("SiLU", kElementwise, perResultElement(4));
  r.describe("RMSNorm", 0, perResultElement(4));
  r.describe("RotaryEmbedding", 0, perResultElement(3));
  r.describe("Positions", kNoArithmetic);
  r.describe("Linear", 0, [&r](const Op &op, const CostShapes &s) {
    const std::vector<int64_t> &x = s.in.at(0), &w = s.in.at(1);
    OpCost c = productCost(numel(x) / static_cast<double>(w[0]), static_cast<double>(w[0]),
                           static_cast<double>(w[1]));
    if (s.has(2)) c.flops += numel(s.out.at(0));
    // The activation costs what its op costs alone, on the result.
    if (std::string a = op.getString("activation", ""); !a.empty())
      c.flops += r.at(a).cost(op, CostShapes{{s.out.at(0)}, {s.out.at(0)}}).flops;
    if (s.has(3)) c.flops += numel(s.out.at(0));  // the residual Add
    return c;
  });
  r.describe("SwiGLU", 0, [](const Op &, const CostShapes &s) {
    const std::vector<int64_t> &x = s.in.at(0), &wg = s.in.at(1);
    double m = numel(x) / static_cast<double>(wg[0]), d = static_cast<double>(wg[0]),
           f = static_cast<double>(wg[1]);
    OpCost c = productCost(m, d, 3 * f);          // gate, up and down: 3 * m*d*f multiply-adds
    c.flops += 5 * m * f;                         // SiLU and the gating product
    if (s.has(4)) c.flops += numel(s.out.at(0));  // the residual Add
    return c;
  });
  r.describe("Attention", 0, attentionCost);
}

}  // namespace etac
