// The frame-separable prefix: see etac/passes/FrameSeparable.h.
#include "etac/passes/FrameSeparable.h"

#include <algorithm>
#include <cstdint>
#include <functional>
#include <optional>
#include <set>

#include "etac/ir/Error.h"
#include "etac/ir/OpKinds.h"
#include "etac/ir/OpRegistry.h"
#include "etac/ir/PackedQkv.h"
#include "etac/passes/CostModel.h"

namespace etac {

bool FramePrefix::contains(const Op *op) const {
  return std::find(ops.begin(), ops.end(), op) != ops.end();
}

namespace {

using Shape = std::vector<int64_t>;

std::optional<Shape> staticShape(const Value *v) {
  if (!v || !v->type.ranked) return std::nullopt;
  Shape s;
  for (const Dim &d : v->type.dims) {
    if (!d.isConstant()) return std::nullopt;
    s.push_back(d.value());
  }
  return s;
}

int64_t product(const Shape &s, size_t from) {
  int64_t p = 1;
  for (size_t i = from; i < s.size(); ++i) p *= s[i];
  return p;
}

int64_t normAxis(int64_t a, size_t rank) {
  return a < 0 ? a + static_cast<int64_t>(rank) : a;
}

std::optional<std::vector<int64_t>> constInts(const Value *v) {
  const Tensor *t = constantOf(v);
  if (!t || isFloat(t->dtype()) || t->isPlaceholder()) return std::nullopt;
  return t->toInts();
}

std::string name(const Value *v) {
  return "%" + v->name;
}

// What one op does to the frame index: the factor of each result, or why
// it is not per frame.
struct Verdict {
  std::vector<FrameFactor> results;
  std::string why;  // empty: per frame
  bool mixes = false;
};

Verdict perFrame(size_t n, const FrameFactor &f) {
  return {std::vector<FrameFactor>(n, f), "", false};
}
Verdict mixing(std::string why) {
  return {{}, std::move(why), true};
}
Verdict notPerFrame(std::string why) {
  return {{}, std::move(why), false};
}

// The factor after a row-major reshape from `in` to `out`, if the frame
// index lies within one axis of `out` (flat extents are kept).
std::optional<FrameFactor> reshaped(const Shape &in, const FrameFactor &f, const Shape &out, int64_t frames) {
  int64_t stride = f.inner * product(in, f.axis + 1);  // flat stride of the frame index
  for (int64_t b = static_cast<int64_t>(out.size()) - 1; b >= 0; --b) {
    int64_t below = product(out, b + 1);
    if (out[b] == 1 || stride < below || stride >= below * out[b]) continue;
    if (stride % below != 0) return std::nullopt;
    int64_t inner = stride / below;
    if (out[b] % (inner * frames) != 0) return std::nullopt;
    return FrameFactor{b, out[b] / (inner * frames), inner};
  }
  return std::nullopt;
}

// Tracks the frame index through the ops of one graph (the model or a
// block body), given the factors of some of its inputs.
class Tracker {
  const Graph &g_;
  int64_t frames_;

 public:
  Tracker(const Graph &g, int64_t frames, std::map<const Value *, FrameFactor> seed,
          std::set<const Value *> constantInputs, std::set<const Value *> imageInputs)
      : g_(g),
        frames_(frames),
        factors(std::move(seed)),
        constantInputs_(std::move(constantInputs)),
        imageInputs_(std::move(imageInputs)) {}

  std::map<const Value *, FrameFactor> factors;
  std::vector<const Op *> ops;  // per-frame ops, in order
  std::string endOp, reason;
  bool endMixes = false;

  // Computed from constants alone (no graph input).
  bool constantDerived(const Value *v) {
    if (!v || constantInputs_.count(v)) return true;
    if (!v->producer) return false;
    auto it = constant_.find(v);
    if (it != constant_.end()) return it->second;
    bool r = true;
    for (const Value *in : v->producer->inputs) r = r && constantDerived(in);
    return constant_[v] = r;
  }

  void run() {
    for (const auto &opPtr : g_.ops()) {
      const Op &op = *opPtr;
      if (op.kind == kind::Constant) continue;
      bool reads = false;
      for (const Value *v : op.inputs) reads = reads || (v && factors.count(v));
      if (!reads) continue;
      Verdict d = verdict(op);
      if (!d.why.empty()) {
        if (endOp.empty()) {
          endOp = nestedEnd_.empty() ? op.describe() : nestedEnd_;
          reason = d.why;
          endMixes = d.mixes;
        }
        nestedEnd_.clear();
        continue;
      }
      for (size_t i = 0; i < op.outputs.size(); ++i) factors[op.outputs[i]] = d.results.at(i);
      ops.push_back(&op);
    }
  }

 private:
  std::set<const Value *> constantInputs_, imageInputs_;
  std::map<const Value *, bool> constant_, fromImages_;
  std::string nestedEnd_;  // the end op inside a Block being judged

  bool fromImages(const Value *v) {
    if (!v) return false;
    if (factors.count(v) || imageInputs_.count(v)) return true;
    if (!v->producer) return false;
    auto it = fromImages_.find(v);
    if (it != fromImages_.end()) return it->second;
    bool r = false;
    for (const Value *in : v->producer->inputs) r = r || fromImages(in);
    return fromImages_[v] = r;
  }

  // Why an operand that does not carry the frame index cannot be read by a
  // per-frame op, or empty: it must be computed from constants, and the same
  // for every frame slot where it meets the frame axis `f` of a result of
  // rank `rank` (right-aligned broadcasting).
  Verdict sameForEveryFrame(const Value *c, size_t rank, const FrameFactor &f) {
    if (!c) return {};
    if (!constantDerived(c))
      return fromImages(c)
                 ? mixing("reads " + name(c) + ", which depends on more than one frame")
                 : notPerFrame("reads " + name(c) + ", which is not computed from the images alone");
    if (!c->type.ranked)
      return notPerFrame("cannot tell whether " + name(c) + " is the same for every frame");
    int64_t b = f.axis - static_cast<int64_t>(rank - c->type.rank());
    if (b < 0 || (c->type.dims[b].isConstant() && c->type.dims[b].value() == 1)) return {};
    const Tensor *t = constantOf(c);
    Verdict unproven = notPerFrame("constant " + name(c) + " differs between frame slots along axis " +
                                   std::to_string(b) + " (a per-slot embedding)");
    if (!t || t->isPlaceholder())
      return notPerFrame("cannot prove that " + name(c) + " is the same for every frame");
    const Shape &s = t->shape();
    int64_t post = product(s, b + 1), n = t->numel();
    int64_t digit = f.inner * post;  // flat stride of the frame index in c
    for (int64_t i = 0; i < n; ++i) {
      int64_t fi = (i / digit) % frames_;
      if (fi == 0) continue;
      if (!(t->getDouble(i) == t->getDouble(i - fi * digit))) return unproven;
    }
    return {};
  }

  // The frame factor of operand i, aligned to rank `rank`, or nullopt.
  std::optional<FrameFactor> aligned(const Op &op, size_t i, size_t rank) {
    const Value *v = op.input(i);
    auto it = v ? factors.find(v) : factors.end();
    if (it == factors.end()) return std::nullopt;
    FrameFactor f = it->second;
    f.axis += static_cast<int64_t>(rank - v->type.rank());
    return f;
  }

  // All operands `which` (default all): the tracked ones agree on one
  // factor at rank `rank`, the others are the same for every frame.
  Verdict broadcasting(const Op &op, size_t rank, size_t results, std::vector<size_t> which = {}) {
    if (which.empty())
      for (size_t i = 0; i < op.inputs.size(); ++i) which.push_back(i);
    std::optional<FrameFactor> f;
    for (size_t i : which)
      if (auto fi = aligned(op, i, rank)) {
        if (f && *f != *fi) return mixing("combines operands that carry the frame index on different axes");
        f = fi;
      }
    for (size_t i : which)
      if (!aligned(op, i, rank))
        if (Verdict d = sameForEveryFrame(op.input(i), rank, *f); !d.why.empty()) return d;
    return perFrame(results, *f);
  }

  // The other operands (not `data`) are computed from constants. For the
  // ops that call this they do not broadcast over the data's frame axis
  // (weights, biases and scales of other axes, Conv kernels, pads, masks of
  // the rows), so they are the same for every frame.
  // `skip`: an operand checked by the caller (a Linear's residual).
  Verdict constantOperands(const Op &op, size_t data, const FrameFactor &f, size_t skip = SIZE_MAX) {
    for (size_t i = 0; i < op.inputs.size(); ++i) {
      const Value *v = op.input(i);
      if (i == data || i == skip || !v) continue;
      if (factors.count(v)) return mixing("reads the frame index in an operand other than its data");
      if (!constantDerived(v)) return sameForEveryFrame(v, 0, f);
    }
    return perFrame(op.outputs.size(), f);
  }

  Verdict verdict(const Op &op);
  Verdict block(const Op &op);
  Verdict matmul(const Op &op);
  Verdict attention(const Op &op);
  Verdict reduction(const Op &op, const FrameFactor &f, size_t rank);
};

Verdict Tracker::block(const Op &op) {
  const Graph &body = *op.regions.at(0);
  std::map<const Value *, FrameFactor> seed;
  std::set<const Value *> constants, images;
  for (size_t i = 0; i < op.inputs.size(); ++i) {
    const Value *v = op.input(i);
    if (auto it = factors.find(v); it != factors.end())
      seed[body.inputs[i]] = it->second;
    else if (constantDerived(v))
      constants.insert(body.inputs[i]);
    else if (fromImages(v))
      images.insert(body.inputs[i]);
  }
  Tracker inner(body, frames_, seed, constants, images);
  inner.run();
  std::string where =
      " in Block " + op.getString("block", "") + "[" + std::to_string(op.getInt("index")) + "]";
  if (!inner.endOp.empty()) {
    nestedEnd_ = inner.endOp + where;
    return {{}, inner.reason, inner.endMixes};
  }
  Verdict d;
  for (const Value *out : body.outputs) {
    auto it = inner.factors.find(out);
    if (it == inner.factors.end())
      return notPerFrame("returns " + name(out) + ", which does not carry the frame index");
    d.results.push_back(it->second);
  }
  // A body op that reads no per-frame value must be computed from constants
  // (a body that also computes from another operand is not per frame).
  for (const auto &bop : body.ops())
    if (std::find(inner.ops.begin(), inner.ops.end(), bop.get()) == inner.ops.end())
      for (const Value *v : bop->outputs)
        if (!inner.constantDerived(v)) {
          nestedEnd_ = bop->describe() + where;
          return notPerFrame("computes from an operand that is not a frame of the images");
        }
  return d;
}

Verdict Tracker::matmul(const Op &op) {
  auto a = staticShape(op.input(0)), b = staticShape(op.input(1)), y = staticShape(op.output());
  if (!a || !b || !y || a->size() < 2 || b->size() < 2)
    return mixing("no per-frame rule for a vector MatMul");
  size_t R = y->size();
  std::optional<FrameFactor> f;
  auto map = [&](size_t i, size_t rank) -> std::optional<std::string> {
    auto it = factors.find(op.input(i));
    if (it == factors.end()) return std::nullopt;
    FrameFactor g = it->second;
    size_t k = rank - 1 - (i == 0 ? 0 : 1);  // the contracted axis
    if (static_cast<size_t>(g.axis) == k) return std::string("contracts the frame axis");
    if (static_cast<size_t>(g.axis) < rank - 2)
      g.axis += static_cast<int64_t>(R - rank);  // batch
    else
      g.axis = static_cast<int64_t>(i == 0 ? R - 2 : R - 1);  // rows of a, columns of b
    if (f && *f != g) return std::string("combines operands that carry the frame index on different axes");
    f = g;
    return std::string();
  };
  for (auto [i, rank] : {std::pair<size_t, size_t>{0, a->size()}, {1, b->size()}})
    if (auto why = map(i, rank); why && !why->empty()) return mixing(*why);
  for (size_t i = 0; i < 2; ++i)
    if (!factors.count(op.input(i))) {
      if (!constantDerived(op.input(i))) return sameForEveryFrame(op.input(i), R, *f);
      if (static_cast<size_t>(f->axis) < R - 2)
        if (Verdict d = sameForEveryFrame(op.input(i), R, *f); !d.why.empty()) return d;
    }
  return perFrame(1, *f);
}

Verdict Tracker::attention(const Op &op) {
  // q[B, Lq, E], k/v[B, Lk, E]: per batch row; a query row reads every key.
  // Packed q, k, v (pack-qkv) are one operand.
  const Value *kv[2] = {op.input(qkvOperand(op, 1)), op.input(qkvOperand(op, 2))};
  auto q = factors.find(op.input(0));
  bool kTracked = factors.count(kv[0]) || factors.count(kv[1]);
  if (q != factors.end() && q->second.axis == 0) {
    for (const Value *x : kv) {
      auto it = factors.find(x);
      if (it == factors.end() || it->second != q->second)
        return mixing("attends from a frame to keys of another frame (" + name(x) + ")");
    }
    for (size_t i = 3; i < op.inputs.size(); ++i) {
      const Value *m = op.input(i);
      if (!m) continue;
      if (!constantDerived(m)) return sameForEveryFrame(m, 3, q->second);
      if (i == 3 && m->type.rank() >= 3 && !(m->type.dims[m->type.rank() - 3] == Dim(1)))
        return notPerFrame("cannot prove that the mask " + name(m) + " is the same for every frame");
    }
    return perFrame(1, q->second);
  }
  if (q != factors.end() && q->second.axis == 1 && !kTracked) {  // queries of a frame over constants
    return constantOperands(op, 0, q->second);
  }
  return mixing("attends over keys or features that carry the frame index");
}

Verdict Tracker::reduction(const Op &op, const FrameFactor &f, size_t rank) {
  std::optional<std::vector<int64_t>> axes;
  if (op.hasAttr("axes"))
    axes = op.getInts("axes");
  else if (op.input(1))
    axes = constInts(op.input(1));
  else if (op.hasAttr("axis"))
    axes = std::vector<int64_t>{op.getInt("axis")};
  else
    axes = std::vector<int64_t>{};
  if (!axes) return mixing("reduces over axes that are not constants");
  if (axes->empty()) {
    if (op.getInt("noop_with_empty_axes", 0)) return perFrame(1, f);
    return mixing("reduces over every axis, the frame axis too");
  }
  int64_t below = 0;
  for (int64_t a : *axes) {
    a = normAxis(a, rank);
    if (a == f.axis) return mixing("reduces over the frame axis");
    below += a < f.axis;
  }
  FrameFactor g = f;
  if (!op.getInt("keepdims", 1)) g.axis -= below;
  return perFrame(1, g);
}

Verdict Tracker::verdict(const Op &op) {
  if (op.kind == kind::Block) return block(op);
  for (const Value *v : op.outputs)
    if (!staticShape(v)) return notPerFrame("result " + name(v) + " has no static shape");
  const Value *x = op.input(0);
  auto xf = x ? factors.find(x) : factors.end();
  size_t R = op.output()->type.rank();
  size_t n = op.outputs.size();
  const std::string &k = op.kind;
  bool dataTracked = xf != factors.end();
  auto needData = [&]() { return mixing("reads the frame index in an operand other than its data"); };

  if (opHas(op, kElementwise) || k == kind::Cast || k == kind::CastLike || k == kind::Dropout)
    return broadcasting(op, R, n);
  if (opHas(op, kView)) {  // flat order kept
    if (!dataTracked) return needData();
    auto g = reshaped(*staticShape(x), xf->second, *staticShape(op.output()), frames_);
    if (!g) return mixing("reshapes the frame index across axes");
    return perFrame(1, *g);
  }
  if (k == kind::MatMul) return matmul(op);
  if (k == kind::Concat) {  // operands of one rank; any of them may carry the index
    Verdict d = broadcasting(op, R, 1);
    if (d.why.empty() && d.results[0].axis == normAxis(op.getInt("axis"), R))
      return mixing("concatenates along the frame axis");
    return d;
  }
  if (k == kind::Attention) return attention(op);
  if (!dataTracked) return needData();
  FrameFactor f = xf->second;
  size_t r = x->type.rank();

  if (k == kind::Transpose) {
    std::vector<int64_t> perm = op.getInts("perm", {});
    if (perm.empty())
      for (size_t i = 0; i < r; ++i) perm.insert(perm.begin(), static_cast<int64_t>(i));
    FrameFactor g = f;
    g.axis = std::find(perm.begin(), perm.end(), f.axis) - perm.begin();
    return perFrame(1, g);
  }
  if (k == kind::Linear || k == kind::RMSNorm) {
    if (f.axis == static_cast<int64_t>(r) - 1) return mixing("mixes along the frame axis (its last)");
    // A Linear's residual (fuse-epilogue) is added element by element to
    // the result: it carries the frame index as the result does, or is the
    // same for every frame, as an Add's operands.
    size_t residual = k == kind::Linear ? 3 : SIZE_MAX;
    if (op.input(residual)) {
      if (std::optional<FrameFactor> g = aligned(op, residual, r)) {
        if (*g != f) return mixing("adds a residual that carries the frame index on another axis");
      } else if (Verdict d = sameForEveryFrame(op.input(residual), r, f); !d.why.empty()) {
        return d;
      }
    }
    return constantOperands(op, 0, f, residual);
  }
  if (k == kind::Gemm) {
    int64_t rows = op.getInt("transA", 0) ? 1 : 0;
    if (f.axis != rows) return mixing("contracts the frame axis");
    FrameFactor g{0, f.outer, f.inner};
    if (Verdict d = constantOperands(op, 0, g); !d.why.empty()) return d;
    if (Verdict d = sameForEveryFrame(op.input(2), 2, g); !d.why.empty()) return d;  // C broadcasts
    return perFrame(1, g);
  }
  if (k == kind::LayerNormalization) {
    if (f.axis >= normAxis(op.getInt("axis", -1), r)) return mixing("normalises over the frame axis");
    return constantOperands(op, 0, f);
  }
  if (k == kind::Softmax || k == kind::LogSoftmax || k == kind::Hardmax) {
    if (f.axis == normAxis(op.getInt("axis", -1), r)) return mixing("normalises along the frame axis");
    return perFrame(1, f);
  }
  if (k == kind::Conv || k == kind::AveragePool || k == kind::MaxPool || k == kind::GlobalAveragePool ||
      k == kind::GlobalMaxPool || k == kind::InstanceNormalization || k == kind::DepthToSpace ||
      k == kind::SpaceToDepth) {
    if (f.axis != 0) return mixing("mixes the frame axis (not its batch axis)");
    return constantOperands(op, 0, f);
  }
  if (k.rfind("Reduce", 0) == 0 || k == kind::ArgMax || k == kind::ArgMin) return reduction(op, f, r);
  if (k == kind::CumSum) {
    auto axis = constInts(op.input(1));
    if (!axis || normAxis(axis->at(0), r) == f.axis) return mixing("accumulates along the frame axis");
    return perFrame(1, f);
  }
  if (k == kind::Gather) {
    int64_t axis = normAxis(op.getInt("axis", 0), r);
    if (axis == f.axis) return mixing("gathers along the frame axis");
    if (!constantDerived(op.input(1))) return mixing("gathers by indices that are not constants");
    FrameFactor g = f;
    if (axis < f.axis) g.axis += static_cast<int64_t>(op.input(1)->type.rank()) - 1;
    return perFrame(1, g);
  }
  if (k == kind::Slice) {
    for (size_t i = 1; i < op.inputs.size(); ++i)
      if (op.input(i) && !constInts(op.input(i))) return mixing("slices by bounds that are not constants");
    auto axes = op.input(3) ? *constInts(op.input(3)) : std::vector<int64_t>{};
    if (!op.input(3))
      for (size_t i = 0; i < constInts(op.input(1))->size(); ++i) axes.push_back(static_cast<int64_t>(i));
    auto steps = op.input(4) ? *constInts(op.input(4)) : std::vector<int64_t>(axes.size(), 1);
    for (size_t i = 0; i < axes.size(); ++i)
      if (normAxis(axes[i], r) == f.axis &&
          (steps[i] != 1 || !(x->type.dims[f.axis] == op.output()->type.dims[f.axis])))
        return mixing("selects some frames (slices the frame axis)");
    return perFrame(1, f);
  }
  if (k == kind::Split) {
    if (normAxis(op.getInt("axis", 0), r) == f.axis) return mixing("splits the frame axis");
    return perFrame(n, f);
  }
  if (k == kind::Pad) {
    if (op.input(3)) return mixing("no per-frame rule for Pad with axes");
    auto pads = constInts(op.input(1));
    if (!pads || (*pads)[f.axis] != 0 || (*pads)[f.axis + r] != 0) return mixing("pads the frame axis");
    return constantOperands(op, 0, f);
  }
  if (k == kind::Expand) {
    FrameFactor g = f;
    g.axis += static_cast<int64_t>(R - r);
    if (!(op.output()->type.dims[g.axis] == x->type.dims[f.axis])) return mixing("broadcasts the frame axis");
    return perFrame(1, g);
  }
  if (k == kind::Tile) {
    auto reps = constInts(op.input(1));
    if (!reps || (*reps)[f.axis] != 1) return mixing("repeats the frame axis");
    return perFrame(1, f);
  }
  return mixing("no per-frame rule for " + k);
}

// The images input and its frame axis: float, static, `[.., F, C, 3, H, W]`.
std::pair<const Value *, int64_t> findImages(const Graph &g) {
  for (const Value *v : g.inputs) {
    auto s = staticShape(v);
    if (!isFloat(v->type.dtype) || !s || s->size() < 5 || (*s)[s->size() - 3] != 3) continue;
    return {v, static_cast<int64_t>(s->size()) - 5};
  }
  fail("frame-separable prefix: the graph has no images input [.., F, C, 3, H, W] (float, static shape)");
}

void addFlops(const Graph &g, const SymbolBindings &dims, double &flops) {
  for (const auto &op : g.ops()) {
    if (op->kind == kind::Constant) continue;
    if (op->kind == kind::Block) {
      addFlops(*op->regions.at(0), dims, flops);
      continue;
    }
    OpCost c;
    if (opCost(*op, dims, c)) flops += c.flops;
  }
}

}  // namespace

FramePrefix findFramePrefix(const Graph &g) {
  FramePrefix p;
  std::tie(p.images, p.imageAxis) = findImages(g);
  p.frames = p.images->type.dims[p.imageAxis].value();
  FrameFactor input{p.imageAxis, 1, 1};
  Tracker t(g, p.frames, {{p.images, input}}, {}, {});
  t.run();
  p.ops = t.ops;
  p.endOp = t.endOp;
  p.reason = t.reason;
  p.endMixes = t.endMixes;
  p.factors[p.images] = input;
  std::set<const Value *> produced;
  for (const Op *op : p.ops)
    for (const Value *v : op->outputs) {
      p.factors[v] = t.factors.at(v);
      produced.insert(v);
    }
  std::set<const Value *> cut;
  for (const auto &op : g.ops())
    if (!p.contains(op.get()))
      for (const Value *v : op->inputs)
        if (produced.count(v)) cut.insert(v);
  for (const Value *v : g.outputs)
    if (produced.count(v)) cut.insert(v);
  for (const Op *op : p.ops)  // in graph order
    for (const Value *v : op->outputs)
      if (cut.count(v)) p.cut.push_back(v);
  return p;
}

double framePrefixFlops(const FramePrefix &p, const SymbolBindings &dims) {
  double flops = 0;
  for (const Op *op : p.ops) {
    if (op->kind == kind::Block) {
      addFlops(*op->regions.at(0), dims, flops);
      continue;
    }
    OpCost c;
    if (opCost(*op, dims, c)) flops += c.flops;
  }
  return flops;
}

}  // namespace etac
