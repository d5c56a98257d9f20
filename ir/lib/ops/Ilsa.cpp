// ILSA ops (family Ilsa): the paper's Intra-LLM Sparse Aggregator as ops that
// a pass inserts at an LLM decoder layer (semantics: models/README.md, "ILSA
// reference"). L is the current sequence length, `positions` the original
// position id of each current position; its view comes from the static
// `visual_segments` attribute of [offset, length, view] triples by original
// position id (etac/ir/Ilsa.h). An offset o < 0 is end-relative, for visual
// tokens after text of dynamic length: it means L0 + o, L0 the original
// sequence length, resolved at run time as L0 = L - visual + (sum of the
// segments' lengths) from the op's `visual` (visual positions present; an
// optional attribute of ILSAAnchors and ILSAProbeScore, default all). A
// segment outside [0, L0) is an error. All scoring is float32.
//   ILSAAnchors(h[1,L,D], positions[L]) {visual_segments, visual?} -> bool[L]
//       Stage 0: text anchors.
//   ILSAScore(q[1,L,H*d], k[1,L,G*d], anchors[L]) {heads, scale, kv_heads} -> f32[L]
//       Stage 1: RoPE-free, mask-free attention of the anchor rows; query
//       head h against k head h / (H/G) (G = kv_heads, default H).
//   ILSAProbeScore(q, k, positions, inv_freq) {heads, scale, visual_segments, visual?} -> f32[L]
//       fastv: causal RoPE'd attention of the last text position.
//   ILSASelect(score[L]?, h[1,L,D], positions[L]) {visual_segments, visual,
//              prune, recycle, strategy, seed} -> i64[L - visual + kept]
//       the kept positions, ascending.
//   ILSAAttention(q, k, v, positions, inv_freq, anchors) {heads, scale, kv_heads, interleaved}
//              -> (f32[1,L,H*dv], f32[L])
//       the ILSA layer's attention fused with its scoring branch: from the
//       same q/k/v, the causal RoPE attention output, exactly
//       Attention(q, k, v, _, positions, inv_freq){causal = 1}, and the
//       RoPE-free anchor scores, exactly ILSAScore(q, k, anchors).
#include "etac/ir/Ilsa.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <string>
#include <vector>

#include "OpUtil.h"
#include "etac/ir/Error.h"
#include "etac/ir/OpRegistry.h"

namespace etac {

std::vector<int64_t> ilsaSplitBudget(int64_t total, const std::vector<int64_t> &counts) {
  int64_t n = 0;
  for (int64_t c : counts) n += c;
  check(n > 0, "internal: ILSA budget split over no tokens");
  std::vector<int64_t> out(counts.size()), order(counts.size());
  rt::ilsaSplitBudget(total, counts.data(), int64_t(counts.size()), out.data(), order.data());
  return out;
}

const std::vector<std::string> &ilsaStrategies() {
  static const std::vector<std::string> s = {"ilsa", "topk-only", "random", "per-view", "fastv"};
  return s;
}

bool isIlsaStrategy(const std::string &s) {
  const auto &all = ilsaStrategies();
  return std::find(all.begin(), all.end(), s) != all.end();
}

bool ilsaStrategyUsesScore(const std::string &s) {
  return s != "random";
}

std::vector<IlsaSegment> parseVisualSegments(const std::vector<int64_t> &a) {
  check(a.size() % 3 == 0, "has ", a.size(), " values, expected [offset, length, view] triples");
  std::vector<IlsaSegment> segs;
  for (size_t i = 0; i < a.size(); i += 3) {
    IlsaSegment s{a[i], a[i + 1], a[i + 2]};
    size_t n = i / 3;
    check(s.length >= 1, "segment ", n, " has length ", s.length, ", expected at least 1");
    check(s.view >= 0, "segment ", n, " has view ", s.view, ", expected at least 0");
    // An end-relative segment (offset < 0, see Ilsa.h) must end by the end.
    check(s.offset >= 0 || s.offset + s.length <= 0, "segment ", n, " (offset ", s.offset, ", length ",
          s.length, ") is end-relative but reaches past the end of the sequence");
    // Ascending and disjoint, as the exporter lists them (sequence order):
    // static ones, then end-relative ones; then a position's view is
    // unambiguous (a static segment against an end-relative one is checked
    // when the length is known, resolveVisualSegments).
    if (!segs.empty()) {
      const IlsaSegment &b = segs.back();
      check(!(b.offset < 0 && s.offset >= 0), "segment ", n, " (offset ", s.offset,
            ") is static but follows an end-relative one");
      check((b.offset < 0) != (s.offset < 0) || b.offset + b.length <= s.offset, "segment ", n, " (offset ",
            s.offset, ") overlaps or precedes the one before it");
    }
    segs.push_back(s);
  }
  return segs;
}

bool ilsaEndRelative(const std::vector<IlsaSegment> &segs) {
  return std::any_of(segs.begin(), segs.end(), [](const IlsaSegment &s) { return s.offset < 0; });
}

int64_t ilsaCapacity(const std::vector<IlsaSegment> &segs) {
  int64_t n = 0;
  for (const IlsaSegment &s : segs) n += s.length;
  return n;
}

int64_t ilsaOriginalLength(const std::vector<IlsaSegment> &segs, int64_t L, int64_t visual) {
  return L - visual + ilsaCapacity(segs);
}

std::vector<IlsaSegment> resolveVisualSegments(const std::vector<IlsaSegment> &segs, int64_t L0) {
  std::vector<IlsaSegment> r;
  for (size_t n = 0; n < segs.size(); ++n) {
    IlsaSegment s = segs[n];
    if (s.offset < 0) s.offset += L0;
    check(s.offset >= 0 && s.offset + s.length <= L0, "visual segment ", n, " (offset ", segs[n].offset,
          ", length ", s.length, ") lies outside the ", L0, " positions of the original sequence");
    check(r.empty() || r.back().offset + r.back().length <= s.offset, "visual segment ", n, " (offset ",
          segs[n].offset, ") overlaps the one before it in a sequence of ", L0, " positions");
    r.push_back(s);
  }
  return r;
}

int64_t ilsaViewOf(const std::vector<IlsaSegment> &segs, int64_t pos) {
  // A handful of segments: a linear scan is clear and fast enough.
  for (const IlsaSegment &s : segs)
    if (pos >= s.offset && pos < s.offset + s.length) return s.view;
  return -1;
}

namespace {

using namespace ops;
using Dims = std::vector<Dim>;

// Operand i must be ranked, of `dt` and rank `rank`.
const TensorType &operand(InferContext &c, size_t i, DType dt, size_t rank, const std::string &what) {
  const TensorType &t = c.in(i);
  if (t.dtype != dt || !t.ranked || t.rank() != rank)
    c.error(what + " must be " + dtypeName(dt) + " of rank " + str(static_cast<int64_t>(rank)) + ", got " +
            t.str());
  return t;
}

// Two sequence lengths that must be equal. Beyond mergeDims (which rejects
// only differing constants), text_len+63 against text_len+96 can never be
// equal either: a mix-up of the sequences before and after a selection.
Dim sameLength(InferContext &c, const Dim &a, const Dim &b, const std::string &what) {
  Dim diff = a - b;
  if (!a.isUnknown() && !b.isUnknown() && diff.isConstant() && diff.value() != 0)
    c.error(what + " differ: " + a.str() + " and " + b.str());
  return mergeDims(a, b, c, what);
}

// A [1, L, X] activation (h, q or k): its dims.
const Dims &sequence3(InferContext &c, size_t i, const std::string &what) {
  const Dims &d = operand(c, i, DType::F32, 3, what).dims;
  mergeDims(d[0], Dim(1), c, "batch of " + what + " (ILSA runs on batch 1)");
  return d;
}

std::vector<IlsaSegment> segments(InferContext &c) {
  try {
    return parseVisualSegments(c.op.getInts("visual_segments"));
  } catch (const Error &e) {
    c.error(std::string("visual_segments ") + e.what());
  }
}

// The segments, checked against the sequence length L of the op's input:
// with `visual` of its positions visual, the original length is
// L0 = L - visual + capacity (Ilsa.h); every segment must lie in [0, L0),
// which is provable for a symbolic L or checked at run time (the kernels).
std::vector<IlsaSegment> checkedSegments(InferContext &c, const Dim &L, int64_t visual) {
  std::vector<IlsaSegment> segs = segments(c);
  int64_t cap = ilsaCapacity(segs);
  if (visual < 0) c.error("visual must not be negative, got " + str(visual));
  if (visual > cap)
    c.error("visual = " + str(visual) + " exceeds the " + str(cap) + " positions of visual_segments");
  if (L.isUnknown()) return segs;
  Dim L0 = L - Dim(visual) + Dim(cap);
  if (L0.isConstant()) {
    try {
      resolveVisualSegments(segs, L0.value());
    } catch (const Error &e) {
      c.error(std::string("visual_segments: ") + e.what());
    }
    return segs;
  }
  // The smallest original length the segments need: every static one ends
  // by it, and the end-relative ones fit after the last static one.
  int64_t staticEnd = 0, tail = 0;
  for (const IlsaSegment &s : segs) {
    if (s.offset >= 0)
      staticEnd = s.offset + s.length;
    else
      tail = std::max(tail, -s.offset);
  }
  Dim spare = L0 - Dim(staticEnd + tail);
  if (spare.isConstant() && spare.value() < 0)
    c.error("visual_segments need at least " + str(staticEnd + tail) +
            " positions, the original sequence has " + L0.str() + " (the input's " + L.str() + " with " +
            str(visual) + " visual)");
  return segs;
}

// heads >= 1 dividing the width E of q and k; the width of a head.
Dim headDim(InferContext &c, const Dim &width) {
  int64_t heads = c.op.getInt("heads");
  if (heads < 1) c.error("heads must be at least 1, got " + str(heads));
  if (width.isConstant() && width.value() % heads != 0)
    c.error("q/k width " + width.str() + " is not a multiple of heads = " + str(heads));
  return width.isConstant() ? Dim(width.value() / heads) : Dim::unknown();
}

void requireScale(InferContext &c) {
  double s = c.op.getFloat("scale", 0.0);
  if (!std::isfinite(s) || s <= 0) c.error("scale must be finite and positive, got " + std::to_string(s));
}

// The `visual` attribute of ILSAAnchors and ILSAProbeScore: the visual
// positions of the op's input, by default all the segments' positions.
int64_t visualPresent(InferContext &c) {
  return c.op.getInt("visual", ilsaCapacity(segments(c)));
}

void inferAnchors(InferContext &c) {
  const Dims &h = sequence3(c, 0, "h");
  Dim L = sameLength(c, h[1], operand(c, 1, DType::I64, 1, "positions").dims[0],
                     "sequence length of h and positions");
  checkedSegments(c, L, visualPresent(c));
  result(c, TensorType(DType::Bool, {L}));
}

// kv_heads (default heads) dividing heads; k [1, L, kv_heads * d].
int64_t kvHeads(InferContext &c) {
  int64_t heads = c.op.getInt("heads"), kv = c.op.getInt("kv_heads", heads);
  if (kv < 1 || heads % std::max<int64_t>(kv, 1))
    c.error("kv_heads must be positive and divide heads = " + str(heads) + ", got " + str(kv));
  return kv;
}

void inferScore(InferContext &c) {
  const Dims &q = sequence3(c, 0, "q"), &k = sequence3(c, 1, "k");
  Dim L = sameLength(c, q[1], k[1], "sequence length of q and k");
  L = sameLength(c, L, operand(c, 2, DType::Bool, 1, "anchors").dims[0], "sequence length of q and anchors");
  int64_t kv = kvHeads(c), heads = c.op.getInt("heads");
  if (kv == heads)
    headDim(c, mergeDims(q[2], k[2], c, "width of q and k"));
  else
    mergeDims(headDim(c, q[2]), k[2].divExact(kv), c, "head size of q and k (kv_heads)");
  requireScale(c);
  result(c, TensorType(DType::F32, {L}));
}

void inferProbeScore(InferContext &c) {
  const Dims &q = sequence3(c, 0, "q"), &k = sequence3(c, 1, "k");
  Dim L = sameLength(c, q[1], k[1], "sequence length of q and k");
  L = sameLength(c, L, operand(c, 2, DType::I64, 1, "positions").dims[0],
                 "sequence length of q and positions");
  checkedSegments(c, L, visualPresent(c));
  Dim d = headDim(c, mergeDims(q[2], k[2], c, "width of q and k"));
  if (d.isConstant() && d.value() % 2 != 0)
    c.error("head width " + d.str() + " must be even for rotate-half RoPE");
  // inv_freq: [d/2], or [1, d/2] as the model's llm.rope_inv_freq buffer is.
  const TensorType &f = c.in(3);
  if (f.dtype != DType::F32 || !f.ranked || f.rank() < 1 || f.rank() > 2)
    c.error("inv_freq must be f32 [d/2] or [1, d/2], got " + f.str());
  if (f.rank() == 2) mergeDims(f.dims[0], Dim(1), c, "leading dim of inv_freq");
  if (d.isConstant()) mergeDims(f.dims.back(), Dim(d.value() / 2), c, "inv_freq size (half the head width)");
  requireScale(c);
  result(c, TensorType(DType::F32, {L}));
}

void inferSelect(InferContext &c) {
  if (c.numInputs() != 3)
    c.error("expects 3 operands (score or _, h, positions), got " + str(static_cast<int64_t>(c.numInputs())));
  std::string strategy = c.op.getString("strategy", "");
  if (!isIlsaStrategy(strategy)) {
    std::string all;
    for (const std::string &s : ilsaStrategies()) all += (all.empty() ? "" : ", ") + s;
    c.error("unknown strategy \"" + strategy + "\" (expected one of " + all + ")");
  }
  const Dims &h = sequence3(c, 1, "h");
  Dim L = sameLength(c, h[1], operand(c, 2, DType::I64, 1, "positions").dims[0],
                     "sequence length of h and positions");
  if (ilsaStrategyUsesScore(strategy)) {
    if (!c.has(0)) c.error("strategy \"" + strategy + "\" needs the score operand");
    L = sameLength(c, L, operand(c, 0, DType::F32, 1, "score").dims[0], "sequence length of score and h");
  } else if (c.has(0)) {
    c.error("strategy \"random\" takes no score (pass _)");
  }
  double prune = c.op.getFloat("prune", -1), recycle = attrFloat(c.op, "recycle");
  if (!(prune >= 0 && prune <= 1)) c.error("prune must be in [0, 1], got " + std::to_string(prune));
  if (!(recycle >= 0 && recycle <= 1)) c.error("recycle must be in [0, 1], got " + std::to_string(recycle));
  int64_t V = c.op.getInt("visual");
  // Every symbol is at least 1; a sequence that may hold fewer than V
  // positions is a wiring mistake, not something to find at run time.
  if (!L.isUnknown() && !provablyLE(Dim(V), L))
    c.error("visual = " + str(V) + " exceeds the sequence length " + L.str());
  checkedSegments(c, L, V);
  IlsaBudget b = ilsaBudget(prune, recycle, V);
  result(c, TensorType(DType::I64, {L.isUnknown() ? L : L - Dim(V - b.kept)}));
}

// ILSAAttention is the causal RoPE attention of the ILSA layer and its
// RoPE-free anchor scoring over the same q and k: (output, score).
std::vector<OpPart> decomposeIlsaAttention(const Op &op) {
  std::map<std::string, Attribute> attrs{{"heads", op.getInt("heads")}, {"scale", op.getFloat("scale", 0)}};
  if (op.hasAttr("kv_heads")) attrs["kv_heads"] = op.getInt("kv_heads");
  std::map<std::string, Attribute> attention = attrs;
  attention["causal"] = int64_t(1);
  attention["interleaved"] = op.getInt("interleaved", 0);
  return {{"Attention", {0, 1, 2, -1, 3, 4}, attention}, {"ILSAScore", {0, 1, 5}, attrs}};
}

// ---- costs (upper bounds where the work depends on the data) ----

// Visual and text positions of an ILSA op over L positions: the visual
// segments' capacity (what the layout holds; at a second ILSA layer fewer are
// present, so this is an upper bound) and the rest.
std::pair<double, double> visualAndText(const Op &op, double L) {
  double v = 0;
  std::vector<int64_t> segs = op.getInts("visual_segments");
  for (size_t i = 1; i < segs.size(); i += 3) v += static_cast<double>(segs[i]);
  if (op.hasAttr("visual")) v = static_cast<double>(op.getInt("visual"));  // the tokens present
  v = std::min(v, L);
  return {v, L - v};
}

// ILSAScore's anchor rows are data-dependent: counted as every text position
// (an upper bound).
OpCost scoreCost(const Op &op, const std::vector<int64_t> &q, double text) {
  double L = static_cast<double>(q[1]), heads = static_cast<double>(op.getInt("heads"));
  OpCost c = productCost(text, static_cast<double>(q[2]), L);  // anchors x keys, all heads
  c.flops += 5 * heads * text * L;
  return c;
}

OpCost anchorsCost(const Op &op, const CostShapes &s) {
  const std::vector<int64_t> &h = s.in.at(0);
  auto [v, text] = visualAndText(op, static_cast<double>(h[1]));
  OpCost c = productCost(v, static_cast<double>(h[2]), text);
  c.flops += 5 * v * text + v;
  return c;
}

OpCost fusedAttentionCost(const Op &op, const CostShapes &s) {
  CostShapes a{{s.in.at(0), s.in.at(1), s.in.at(2), {}, s.in.at(3), s.in.at(4)}, {s.out.at(0)}};
  OpCost c = attentionCost(op, a);
  // The anchors are text positions: ILSAAnchors' layout gives how many.
  const Value *anchors = op.input(5);
  double L = static_cast<double>(s.in.at(0)[1]), text = L;
  if (anchors->producer && anchors->producer->kind == "ILSAAnchors")
    text = visualAndText(*anchors->producer, L).second;
  OpCost sc = scoreCost(op, s.in.at(0), text);
  c.flops += sc.flops;
  c.macs += sc.macs;
  return c;
}

OpCost probeScoreCost(const Op &op, const CostShapes &s) {
  const std::vector<int64_t> &q = s.in.at(0);
  double L = static_cast<double>(q[1]), heads = static_cast<double>(op.getInt("heads"));
  OpCost c = productCost(1, static_cast<double>(q[2]), L);
  c.flops += 5 * heads * L + 6 * static_cast<double>(q[2]) * (L + 1);
  return c;
}

// Diversity: normalise, per-view sums, dot products.
OpCost selectCost(const Op &op, const CostShapes &s) {
  return {4 * static_cast<double>(op.getInt("visual")) * static_cast<double>(s.in.at(1)[2]), 0};
}

}  // namespace

void registerIlsaOps(OpRegistry &r) {
  r.add({"ILSAAnchors",
         2,
         2,
         1,
         1,
         {{"visual_segments", AttrKind::Ints, true}, {"visual", AttrKind::Int}},
         inferAnchors,
         "ILSA stage 0: text positions whose mean softmax(H_V H_T^T) share exceeds the mean"});
  r.add({"ILSAScore",
         3,
         3,
         1,
         1,
         {{"heads", AttrKind::Int, true}, {"scale", AttrKind::Float, true}, {"kv_heads", AttrKind::Int}},
         inferScore,
         "ILSA stage 1: per position, mean over heads and anchors of softmax(scale q_a k^T), no RoPE, no "
         "mask"});
  r.add({"ILSAProbeScore",
         4,
         4,
         1,
         1,
         {{"heads", AttrKind::Int, true},
          {"scale", AttrKind::Float, true},
          {"visual_segments", AttrKind::Ints, true},
          {"visual", AttrKind::Int}},
         inferProbeScore,
         "ILSA fastv score: head-mean causal RoPE'd attention row of the last text position"});
  r.add({"ILSAAttention",
         6,
         6,
         2,
         2,
         {{"heads", AttrKind::Int, true},
          {"scale", AttrKind::Float, true},
          {"kv_heads", AttrKind::Int},
          {"interleaved", AttrKind::Int}},
         inferDecomposed,
         "the ILSA layer's causal RoPE attention fused with its RoPE-free anchor scoring: (output, score)"});
  r.at("ILSAAttention").decompose = decomposeIlsaAttention;
  // Score is the optional first operand ("random" has none); its count is
  // checked by the type function, as the registry's minimum would require it.
  r.add({"ILSASelect",
         0,
         3,
         1,
         1,
         {{"visual_segments", AttrKind::Ints, true},
          {"visual", AttrKind::Int, true},
          {"prune", AttrKind::Float, true},
          {"recycle", AttrKind::Float, false, Attribute(kIlsaDefaultRecycle)},
          {"strategy", AttrKind::String, true},
          {"seed", AttrKind::Int}},
         inferSelect,
         "ILSA selection: the kept positions (ascending) for a strategy and budget"});

  r.describe("ILSAAnchors", 0, anchorsCost);
  r.describe("ILSAScore", 0, [](const Op &op, const CostShapes &s) {
    return scoreCost(op, s.in.at(0), static_cast<double>(s.in.at(0)[1]));
  });
  r.describe("ILSAAttention", 0, fusedAttentionCost);
  r.describe("ILSAProbeScore", 0, probeScoreCost);
  r.describe("ILSASelect", 0, selectCost);
}

}  // namespace etac
