// The attention fusions (Pattern.h), after fuse-linear:
//   fuse-rope       x*cos(e) + concat(-x[d/2:], x[:d/2])*sin(e), e = concat(f, f),
//                   f = float(pos)[:, None] * inv_freq  ->  RotaryEmbedding(x, pos, inv_freq)
//   fuse-attention  head split, (RoPE,) q k^T, scale, (mask,) softmax(-1), @ v, head merge
//                   ->  Attention(q, k, v, mask?, pos?, inv_freq?), causal masks -> causal=1
// cos, sin and the mask are computed once and read by every layer, so they are
// leaves of the patterns, checked by the build callbacks; they die with the
// last layer fused.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>

#include "AttentionLayout.h"
#include "MaskProof.h"
#include "Pattern.h"
#include "Values.h"
#include "etac/ir/Error.h"
#include "etac/ir/OpKinds.h"
#include "etac/ir/OpRegistry.h"
#include "etac/ir/Verifier.h"
#include "etac/passes/Pass.h"
#include "etac/passes/Remarks.h"

namespace etac {

namespace {

using namespace pattern;

// The producer of v if it is an op of `kind` (result 0), else null.
const Op *producedBy(const Value *v, const char *kind) {
  return v && v->producer && v->producer->kind == kind && v->resultIndex == 0 ? v->producer : nullptr;
}

bool constIntsAre(const Value *v, const std::vector<int64_t> &want) {
  return constInts(v) == want;
}

int64_t rankOf(const Value &v) {
  return v.type.ranked ? static_cast<int64_t>(v.type.rank()) : -1;
}

// An axis attribute (or the axes of an Unsqueeze operand) naming the last of
// `rank` axes.
bool isLastAxis(int64_t axis, int64_t rank) {
  return rank > 0 && (axis == -1 || axis == rank - 1);
}

bool concatOnLastAxis(const Op &o) {
  return isLastAxis(o.getInt("axis"), rankOf(*o.output()));
}

// ---- fuse-rope ----
//
// y = x*C + rot(x)*S, Add and Muls in either order, where
//   rot(x) is rotate-half  concat(-x[.., d/2:], x[.., :d/2])             (LLaMA)
//          or interleaved  flatten(stack(-x[.., 1::2], x[.., 0::2]))    (GPT-J)
//   C, S   are cos and sin of the angles of each element's pair, broadcast
//          over x's other axes: pos[l] * f[i], i = e % (d/2) (rotate-half) or
//          e / 2 (interleaved), either computed (f = float(pos)[:, None] *
//          inv_freq, laid out as concat(f, f) or flatten(stack(f, f))), or
//          gathered by position ids from constant cos/sin caches whose every
//          row is proven to be cos/sin(p * f) for a frequency vector f
//          recovered from the cache.
// The sequence axis is x's second-last (or third-last, as GPT-J rotates
// [B, L, H, d] before the head transpose: then the rotation is wrapped in two
// Transposes).

// v with Unsqueezes/Reshapes that only add or remove unit dims undone.
const Value *stripUnit(const Value *v) {
  for (;;) {
    const Op *o = v->producer;
    if (!o || (o->kind != kind::Unsqueeze && o->kind != kind::Reshape && o->kind != kind::Squeeze)) return v;
    const TensorType &a = o->input(0)->type, &b = v->type;
    if (!a.ranked || !b.ranked) return v;
    std::vector<Dim> na, nb;
    for (const Dim &d : a.dims)
      if (!(d.isConstant() && d.value() == 1)) na.push_back(d);
    for (const Dim &d : b.dims)
      if (!(d.isConstant() && d.value() == 1)) nb.push_back(d);
    if (na != nb) return v;
    v = o->input(0);
  }
}

// Slice(x, start, end>=d, last axis, step): its start, or nullopt.
std::optional<int64_t> lastAxisSliceFrom(const Op *s, const Value *x, int64_t step, int64_t end) {
  if (!s || s->kind != kind::Slice || s->input(0) != x || s->inputs.size() < 4) return std::nullopt;
  auto st = constInts(s->input(1)), en = constInts(s->input(2)), ax = constInts(s->input(3));
  if (!st || !en || !ax || st->size() != 1 || en->size() != 1 || ax->size() != 1) return std::nullopt;
  if (!isLastAxis((*ax)[0], rankOf(*x))) return std::nullopt;
  int64_t sp = 1;
  if (s->inputs.size() > 4 && s->input(4)) {
    auto steps = constInts(s->input(4));
    if (!steps || steps->size() != 1) return std::nullopt;
    sp = (*steps)[0];
  }
  if (sp != step || (*en)[0] < end) return std::nullopt;
  return (*st)[0];
}

// The x that rot(x) rotates, and whether interleaved.
std::optional<std::pair<Value *, bool>> rotationOf(const Value *r) {
  const Op *o = r->producer;
  if (!o) return std::nullopt;
  if (o->kind == kind::Concat && o->inputs.size() == 2 && concatOnLastAxis(*o)) {
    // rotate-half: concat(-x[d/2:], x[:d/2])
    const Op *neg = producedBy(o->input(0), "Neg");
    const Op *lo = o->input(1)->producer;
    if (!neg || !lo || lo->kind != kind::Slice) return std::nullopt;
    Value *x = lo->input(0);
    const Dim &d = x->type.ranked && x->type.rank() ? x->type.dims.back() : Dim::unknown();
    if (!d.isConstant() || d.value() % 2) return std::nullopt;
    int64_t half = d.value() / 2;
    auto hiStart = lastAxisSliceFrom(neg->input(0)->producer, x, 1, d.value());
    auto loStart = lastAxisSliceFrom(lo, x, 1, half);
    const auto &loEnd = constInts(lo->input(2));
    if (hiStart != half || loStart != 0 || !loEnd || (*loEnd)[0] != half) return std::nullopt;
    return std::make_pair(x, false);
  }
  if (o->kind == kind::Reshape || o->kind == kind::Flatten) {
    // interleaved: flatten(stack(-x[1::2], x[0::2]), -2)
    const Op *cat = producedBy(o->input(0), "Concat");
    if (!cat || cat->inputs.size() != 2 || !concatOnLastAxis(*cat)) return std::nullopt;
    const Value *a = stripUnit(cat->input(0)), *b = stripUnit(cat->input(1));
    const Op *neg = producedBy(a, "Neg");
    if (!neg) return std::nullopt;
    const Value *odd = stripUnit(neg->input(0));
    const Op *evenS = b->producer;
    if (!evenS || evenS->kind != kind::Slice) return std::nullopt;
    Value *x = evenS->input(0);
    const Dim &d = x->type.ranked && x->type.rank() ? x->type.dims.back() : Dim::unknown();
    if (!d.isConstant() || d.value() % 2 || r->type.dims != x->type.dims) return std::nullopt;
    // The stack's new axis is last: cat is [.., d/2, 2].
    const TensorType &ct = cat->output()->type;
    if (!ct.ranked || ct.rank() != x->type.rank() + 1 || ct.dims.back() != Dim(2)) return std::nullopt;
    if (lastAxisSliceFrom(odd->producer, x, 2, d.value()) != 1 ||
        lastAxisSliceFrom(evenS, x, 2, d.value()) != 0)
      return std::nullopt;
    return std::make_pair(x, true);
  }
  return std::nullopt;
}

// The angles: positions (i64 [L] or [1, L]) and inv_freq (a value, or a
// constant recovered from caches).
struct Angles {
  Value *pos = nullptr;
  Value *invFreq = nullptr;
  std::optional<Tensor> recovered;
  // Or positions 0..n-1 of dim `axis` of `shapeOf` (a float Range(0, n, 1) of
  // n = Gather(Shape(shapeOf), axis)): Positions(shapeOf){axis}.
  Value *shapeOf = nullptr;
  int64_t axis = 0;
};

// float(0, 1, ..., n-1) as Range(0, Cast(Gather(Shape(v), axis)), 1): v and axis.
std::optional<std::pair<Value *, int64_t>> floatIotaOfDim(const Value *r) {
  const Op *range = producedBy(r, "Range");
  const Tensor *st = range ? constantOf(range->input(0)) : nullptr,
               *dl = range ? constantOf(range->input(2)) : nullptr;
  if (!st || !dl || st->numel() != 1 || dl->numel() != 1 || st->getDouble(0) != 0 || dl->getDouble(0) != 1)
    return std::nullopt;
  const Op *cast = producedBy(range->input(1), "Cast");
  const Op *gather = cast ? producedBy(cast->input(0), "Gather") : nullptr;
  const Op *shape = gather ? producedBy(gather->input(0), "Shape") : nullptr;
  auto idx = gather ? constInts(gather->input(1)) : std::nullopt;
  if (!shape || !idx || idx->size() != 1 || shape->hasAttr("start") || shape->hasAttr("end"))
    return std::nullopt;
  Value *v = shape->input(0);
  int64_t axis = (*idx)[0] < 0 ? (*idx)[0] + rankOf(*v) : (*idx)[0];
  if (axis < 0 || axis >= rankOf(*v)) return std::nullopt;
  return std::make_pair(v, axis);
}

// f = float(pos)[:, None] * inv_freq: pos and inv_freq. Also newer HF's
// (inv_freq[None, :, None] @ float(pos)[:, None, :]).transpose(1, 2) with a
// constant inv_freq.
std::optional<Angles> outerAngles(const Value *f) {
  if (const Op *t = producedBy(f, "Transpose")) {
    const Op *mm = producedBy(t->input(0), "MatMul");
    int64_t r = rankOf(*f);
    std::vector<int64_t> swapLast;
    for (int64_t k = 0; k < r; ++k) swapLast.push_back(k);
    if (r >= 2) std::swap(swapLast[r - 1], swapLast[r - 2]);
    if (!mm || !t->hasAttr("perm") || t->getInts("perm") != swapLast) return std::nullopt;
    const Tensor *inv = constantOf(mm->input(0));
    const Op *cast = producedBy(stripUnit(mm->input(1)), "Cast");
    if (!inv || inv->dtype() != DType::F32 || !cast) return std::nullopt;
    // inv [.., d/2, 1] (leading 1s), positions [.., 1, L].
    for (size_t k = 0; k < inv->rank(); ++k)
      if (k + 2 != inv->rank() && inv->dim(k) != 1) return std::nullopt;
    const TensorType &pt = mm->input(1)->type;
    if (!pt.ranked || pt.rank() < 2 || pt.dims[pt.rank() - 2] != Dim(1)) return std::nullopt;
    Value *pos = const_cast<Value *>(stripUnit(cast->input(0)));
    if (pos->type.dtype != DType::I64) return std::nullopt;
    Tensor flat(DType::F32, {inv->numel()});
    std::memcpy(flat.raw(), inv->raw(), inv->nbytes());
    return Angles{pos, nullptr, flat};
  }
  const Op *mul = f->producer;
  if (!mul || (mul->kind != kind::Mul && mul->kind != kind::MatMul)) return std::nullopt;
  for (int side = 0; side < 2; ++side) {
    if (mul->kind == kind::MatMul && side == 1) break;  // positions [L, 1] @ inv_freq [1, d/2]
    const Value *col = mul->input(side);
    const Op *unsq = producedBy(col, "Unsqueeze");
    if (!unsq || !(constIntsAre(unsq->input(1), {1}) || constIntsAre(unsq->input(1), {-1}))) continue;
    Angles found;
    if (auto iota = floatIotaOfDim(unsq->input(0))) {
      found.shapeOf = iota->first;
      found.axis = iota->second;
    } else {
      const Op *cast = producedBy(unsq->input(0), "Cast");
      if (!cast || cast->output()->type.dtype != DType::F32) continue;
      found.pos = cast->input(0);
      if (found.pos->type.dtype != DType::I64 || rankOf(*found.pos) != 1) continue;
    }
    Value *inv = mul->input(1 - side);
    // inv_freq [d/2], [1, d/2] or its Unsqueeze at 0.
    if (const Op *u = producedBy(inv, "Unsqueeze"))
      if (constIntsAre(u->input(1), {0})) inv = u->input(0);
    if (inv->type.dtype != DType::F32 || rankOf(*inv) < 1 || rankOf(*inv) > 2) continue;
    found.invFreq = inv;
    return found;
  }
  return std::nullopt;
}

// e laid out for the rotation: concat(f, f) or flatten(stack(f, f)): f.
const Value *pairAngles(const Value *e, bool interleaved) {
  e = stripUnit(e);
  const Op *o = e->producer;
  if (!o) return nullptr;
  if (!interleaved) {
    if (o->kind != kind::Concat || o->inputs.size() != 2 || o->input(0) != o->input(1) ||
        !concatOnLastAxis(*o))
      return nullptr;
    return stripUnit(o->input(0));
  }
  if (o->kind != kind::Reshape && o->kind != kind::Flatten) return nullptr;
  const Op *cat = producedBy(o->input(0), "Concat");
  if (!cat || cat->inputs.size() != 2 || !concatOnLastAxis(*cat) || cat->output()->type.dims.back() != Dim(2))
    return nullptr;
  const Value *a = stripUnit(cat->input(0)), *b = stripUnit(cat->input(1));
  return a == b ? a : nullptr;
}

// Recovers f[d/2] from constant cos/sin caches [P, d] and proves every row p
// is cos/sin(float(p) * f[i]) in f32 (i the pair of column e), to 2e-6.
std::optional<Tensor> provenCacheFrequencies(const Tensor &c, const Tensor &s, bool interleaved) {
  if (c.rank() != 2 || s.shape() != c.shape() || c.dim(0) < 2 || c.dim(1) % 2) return std::nullopt;
  int64_t rows = c.dim(0), d = c.dim(1), half = d / 2;
  auto pair = [&](int64_t e) { return interleaved ? e / 2 : e % half; };
  auto col = [&](int64_t i) { return interleaved ? 2 * i : i; };
  std::vector<float> f(half);
  for (int64_t i = 0; i < half; ++i) {
    // Row 1 holds the angle itself; the f32 nearest it that best explains
    // the last row (whose angle is the largest) is the frequency.
    double a = std::atan2(s.getDouble(d + col(i)), c.getDouble(d + col(i)));
    float best = static_cast<float>(a), bestErr = INFINITY;
    float cand = static_cast<float>(a);
    for (int k = 0; k < 8; ++k) cand = std::nextafter(cand, -INFINITY);
    for (int k = 0; k < 17; ++k, cand = std::nextafter(cand, INFINITY)) {
      float ang = static_cast<float>(rows - 1) * cand;
      float err = std::fabs(std::cos(ang) - static_cast<float>(c.getDouble((rows - 1) * d + col(i)))) +
                  std::fabs(std::sin(ang) - static_cast<float>(s.getDouble((rows - 1) * d + col(i))));
      if (err < bestErr) bestErr = err, best = cand;
    }
    f[i] = best;
  }
  for (int64_t p = 0; p < rows; ++p)
    for (int64_t e = 0; e < d; ++e) {
      float ang = static_cast<float>(p) * f[pair(e)];
      if (std::fabs(std::cos(ang) - c.getDouble(p * d + e)) > 2e-6 ||
          std::fabs(std::sin(ang) - s.getDouble(p * d + e)) > 2e-6)
        return std::nullopt;
    }
  return Tensor::fromVector<float>(DType::F32, {half}, f);
}

// The non-unit dims of t, and the axis of t each one is.
std::vector<std::pair<Dim, int64_t>> nonUnitDims(const TensorType &t) {
  std::vector<std::pair<Dim, int64_t>> r;
  for (size_t k = 0; k < t.rank(); ++k)
    if (!(t.dims[k].isConstant() && t.dims[k].value() == 1))
      r.emplace_back(t.dims[k], static_cast<int64_t>(k));
  return r;
}

// A constant cos/sin cache [P, d], possibly sliced to its first rows, as a
// [P, d] table. Unit dims are immaterial: HF keeps the caches as
// [1, 1, P, d], slices them along the rows (axis 2) and squeezes the leading
// unit dims before gathering.
std::optional<Tensor> cacheTable(const Value *v) {
  v = stripUnit(v);
  if (const Op *s = producedBy(v, "Slice")) {
    const TensorType &in = s->input(0)->type;
    auto nu = in.ranked ? nonUnitDims(in) : std::vector<std::pair<Dim, int64_t>>{};
    auto st = constInts(s->input(1));
    auto ax =
        s->input(3) ? constInts(s->input(3)) : std::optional<std::vector<int64_t>>(std::vector<int64_t>{0});
    bool step1 = !s->input(4) || constIntsAre(s->input(4), {1});
    if (!st || !ax || st->size() != 1 || ax->size() != 1 || (*st)[0] != 0 || !step1 || nu.size() != 2)
      return std::nullopt;
    // The sliced axis must be the rows: the first of the two non-unit dims
    // (the other one, d, is last).
    int64_t axis = (*ax)[0] < 0 ? (*ax)[0] + rankOf(*s->input(0)) : (*ax)[0];
    if (axis != nu[0].second || nu[1].second != rankOf(*s->input(0)) - 1) return std::nullopt;
    v = stripUnit(s->input(0));
  }
  const Tensor *t = constantOf(v);
  if (!t || !isFloat(t->dtype())) return std::nullopt;
  auto nu = nonUnitDims(t->type());
  if (nu.size() != 2 || nu[1].second != static_cast<int64_t>(t->rank()) - 1) return std::nullopt;
  return t->reshaped({nu[0].first.value(), nu[1].first.value()});
}

// The angles of C = cos and S = sin, for a rotation of that kind.
std::optional<Angles> anglesOf(const Value *c, const Value *s, bool interleaved) {
  const Value *cb = stripUnit(c), *sb = stripUnit(s);
  const Op *co = cb->producer, *so = sb->producer;
  if (!co || !so) return std::nullopt;
  if (co->kind == kind::Cos && so->kind == kind::Sin) {
    const Value *e = stripUnit(co->input(0));
    if (stripUnit(so->input(0)) != e) return std::nullopt;
    const Value *f = pairAngles(e, interleaved);
    return f ? outerAngles(f) : std::nullopt;
  }
  if (co->kind == kind::Gather && so->kind == kind::Gather && co->input(1) == so->input(1) &&
      co->getInt("axis", 0) == 0 && so->getInt("axis", 0) == 0) {
    auto tc = cacheTable(co->input(0)), ts = cacheTable(so->input(0));
    Value *ids = co->input(1);
    if (!tc || !ts || ids->type.dtype != DType::I64) return std::nullopt;
    auto f = provenCacheFrequencies(*tc, *ts, interleaved);
    if (!f) return std::nullopt;
    return Angles{ids, nullptr, f};
  }
  return std::nullopt;
}

// The axis (from the right: 2 or 3) of x along which a cos/sin table c
// broadcast to x varies besides the last, or 0.
int seqAxisOf(const Value &c, const Value &x) {
  const TensorType &t = c.type, &xt = x.type;
  if (!t.ranked || !xt.ranked || t.rank() > xt.rank() || t.dims.back() != xt.dims.back()) return 0;
  int found = 0;
  for (size_t k = 2; k <= t.rank(); ++k) {
    const Dim &d = t.dims[t.rank() - k];
    if (d.isConstant() && d.value() == 1) continue;
    if (found || (d != xt.dims[xt.rank() - k] && !d.isUnknown()))
      return 0;  // '?': a length shape inference lost
    found = static_cast<int>(k);
  }
  return found == 0 && xt.rank() >= 2 && xt.dims[xt.rank() - 2] == Dim(1) ? 2 : found;
}

// Whether two types agree where both dims are known.
bool sameOrUnknown(const TensorType &a, const TensorType &b) {
  if (!a.ranked || !b.ranked || a.rank() != b.rank()) return false;
  for (size_t i = 0; i < a.rank(); ++i)
    if (a.dims[i] != b.dims[i] && !a.dims[i].isUnknown() && !b.dims[i].isUnknown()) return false;
  return true;
}

// What the RoPEs of one run share: fuse-attention requires q and k to read the
// same position and frequency values, so each is made once.
struct RopeShared {
  std::vector<Value *> invFreqs;                   // one constant per recovered vector
  std::map<const Value *, Value *> flatPositions;  // ids [1, L] -> their [L] Reshape
};

// Replaces `root` (the value x*C + rot(x)*S) by RotaryEmbedding(x, ...);
// false if the positions do not fit.
bool emitRope(Graph &g, Op *root, Value *x, const Angles &ang, bool inter, int seq, RopeShared &shared) {
  Op *add = root;
  const Dim &len = x->type.dims[x->type.rank() - seq];
  // Positions [L] (ids [1, L] of batch 1 flattened).
  Value *pos = ang.pos;
  if (ang.shapeOf) {
    if (ang.shapeOf->type.dims[ang.axis] != len) return false;
    pos = nullptr;
    for (const auto &o : g.ops())  // one Positions per dim: q and k share it
      if (o->kind == kind::Positions && o->input(0) == ang.shapeOf && o->getInt("axis") == ang.axis)
        pos = o->output();
    if (!pos)
      pos = g.addOp("Positions", {ang.shapeOf}, {{"axis", ang.axis}},
                    {{"rope.positions", TensorType(DType::I64, {len})}}, add)
                ->output();
  }
  // ids = positions[None] (an Unsqueeze, or HF's view(-1, L)): the positions.
  if (const Value *p = stripUnit(pos); rankOf(*p) == 1 && p->type.dims[0] == len)
    pos = const_cast<Value *>(p);
  if (rankOf(*pos) == 2 && pos->type.dims[0] == Dim(1) && pos->type.dims[1] == len) {
    Value *&flat = shared.flatPositions[pos];
    if (!flat) {
      Tensor shape = Tensor::fromVector<int64_t>(DType::I64, {1}, {-1});
      Value *sv =
          g.addOp("Constant", {}, {{"value", shape}}, {{pos->name + ".flat_shape", shape.type()}}, add)
              ->output();
      flat = g.addOp("Reshape", {pos, sv}, {}, {{pos->name + ".flat", TensorType(DType::I64, {len})}}, add)
                 ->output();
    }
    pos = flat;
  }
  if (rankOf(*pos) != 1 || pos->type.dims[0] != len) return false;
  Value *inv = ang.invFreq;
  if (!inv) {  // one constant per recovered vector: q and k then share it
    for (Value *c : shared.invFreqs)
      if (c->producer->getTensor("value").bitwiseEqual(*ang.recovered)) inv = c;
    if (!inv) {
      inv = g.addOp("Constant", {}, {{"value", *ang.recovered}}, {{"rope.inv_freq", ang.recovered->type()}},
                    g.ops().front().get())
                ->output();
      shared.invFreqs.push_back(inv);
    }
  }
  std::map<std::string, Attribute> attrs;
  if (inter) attrs["interleaved"] = int64_t{1};
  Value *old = root->output();
  std::string name = old->name;
  if (!g.isGraphOutput(old)) g.rename(old, name + ".fused");
  Value *in = x, *res;
  std::vector<int64_t> perm;
  if (seq == 3) {  // rotate [.., L, H, d] as [.., H, L, d]
    int64_t r = rankOf(*x);
    for (int64_t k = 0; k < r; ++k) perm.push_back(k);
    std::swap(perm[r - 3], perm[r - 2]);
    TensorType t = x->type;
    std::swap(t.dims[r - 3], t.dims[r - 2]);
    in = g.addOp("Transpose", {x}, {{"perm", perm}}, {{x->name + ".seq", t}}, add)->output();
  }
  res = g.addOp("RotaryEmbedding", {in, pos, inv}, attrs, {{seq == 3 ? name + ".rot" : name, in->type}}, add)
            ->output();
  if (seq == 3) res = g.addOp("Transpose", {res}, {{"perm", perm}}, {{name, x->type}}, add)->output();
  g.replaceAllUsesWith(old, res);
  return true;
}

size_t fuseRope(Graph &g) {
  std::vector<Op *> adds;
  for (const auto &o : g.ops())
    if (o->kind == kind::Add) adds.push_back(o.get());
  size_t fused = 0;
  RopeShared shared;
  // The products and the rotation must have no other use (else they stay
  // and the fusion saves nothing).
  std::map<const Value *, int> uses;
  // A Shape reads no elements (flatten's target shape often reads the stack's).
  for (const auto &o : g.ops())
    if (o->kind != kind::Shape)
      for (const Value *in : o->inputs) ++uses[in];
  for (const Value *out : g.outputs) uses[out] += 2;
  auto onlyUse = [&](const Value *v) { return uses[v] == 1; };
  auto rotationPrivate = [&](const Value *r) {
    for (const Op *o = r->producer; o && o->kind != kind::Slice; o = o->input(0)->producer) {
      if (!onlyUse(o->output())) return false;
      if (o->kind == kind::Concat)
        for (const Value *in : o->inputs)
          for (const Op *p = in->producer; p && p->kind != kind::Slice; p = p->input(0)->producer)
            if (!onlyUse(p->output())) return false;
      if (o->kind == kind::Concat) return true;
    }
    return true;
  };
  for (Op *add : adds) {
    for (int i = 0; i < 2; ++i) {
      const Op *m1 = producedBy(add->input(i), "Mul"), *m2 = producedBy(add->input(1 - i), "Mul");
      if (!m1 || !m2 || !onlyUse(m1->output()) || !onlyUse(m2->output())) continue;
      std::optional<Angles> ang;
      Value *x = nullptr;
      bool inter = false;
      int seq = 0;
      for (int a = 0; a < 2 && !ang; ++a)
        for (int b = 0; b < 2 && !ang; ++b) {
          auto rot = rotationOf(m2->input(b));
          if (!rot || rot->first != m1->input(a) || !rotationPrivate(m2->input(b))) continue;
          x = rot->first;
          inter = rot->second;
          const Value *c = m1->input(1 - a), *s = m2->input(1 - b);
          seq = seqAxisOf(*c, *x);
          if (!seq || seqAxisOf(*s, *x) != seq) continue;
          ang = anglesOf(c, s, inter);
        }
      if (!ang || !sameOrUnknown(x->type, add->output()->type) || x->type.dtype != DType::F32) continue;
      if (!emitRope(g, add, x, *ang, inter, seq, shared)) continue;
      ++fused;
      break;
    }
  }
  // The complex-multiply spelling of interleaved RoPE (Meta LLaMA, GPT-J):
  // flatten(stack(x1*c - x2*s, x1*s + x2*c)), x1 = x[.., 0::2], x2 = x[.., 1::2],
  // c, s = cos, sin of the pair angles f [L, d/2].
  std::vector<Op *> flats;
  for (const auto &o : g.ops())
    if (o->kind == kind::Reshape || o->kind == kind::Flatten) flats.push_back(o.get());
  for (Op *r : flats) {
    const Op *cat = producedBy(r->input(0), "Concat");
    if (!cat || cat->inputs.size() != 2 || !concatOnLastAxis(*cat) ||
        cat->output()->type.dims.back() != Dim(2))
      continue;
    const Op *sub = producedBy(stripUnit(cat->input(0)), "Sub"),
             *sum = producedBy(stripUnit(cat->input(1)), "Add");
    if (!sub || !sum) continue;
    // A product slice * trig: the slice's start (0 even, 1 odd), x, and Cos/Sin.
    struct Term {
      int64_t start;
      Value *x;
      const char *trig;
      const Value *angle;
    };
    auto term = [&](const Value *v) -> std::optional<Term> {
      const Op *m = producedBy(v, "Mul");
      if (!m) return std::nullopt;
      for (int side = 0; side < 2; ++side) {
        const Op *sl = m->input(side)->producer;
        const Op *t = stripUnit(m->input(1 - side))->producer;
        if (!sl || sl->kind != kind::Slice || !t || (t->kind != kind::Cos && t->kind != kind::Sin)) continue;
        Value *x = sl->input(0);
        if (!x->type.ranked || !x->type.dims.back().isConstant()) continue;
        auto st = lastAxisSliceFrom(sl, x, 2, x->type.dims.back().value());
        if (!st || (*st != 0 && *st != 1)) continue;
        return Term{*st, x, t->kind == kind::Cos ? "Cos" : "Sin", stripUnit(t->input(0))};
      }
      return std::nullopt;
    };
    auto a1 = term(sub->input(0)), a2 = term(sub->input(1)), b1 = term(sum->input(0)),
         b2 = term(sum->input(1));
    if (!a1 || !a2 || !b1 || !b2) continue;
    if (b1->start == 1) std::swap(b1, b2);
    // x1*c - x2*s and x1*s + x2*c, one x, one angle.
    bool ok = a1->start == 0 && a2->start == 1 && std::string(a1->trig) == "Cos" &&
              std::string(a2->trig) == "Sin" && b1->start == 0 && b2->start == 1 &&
              std::string(b1->trig) == "Sin" && std::string(b2->trig) == "Cos";
    Value *x = a1->x;
    for (const Term *t : {&*a2, &*b1, &*b2}) ok = ok && t->x == x && t->angle == a1->angle;
    if (!ok || !sameOrUnknown(x->type, r->output()->type) || x->type.dtype != DType::F32) continue;
    const TensorType &ht = sub->input(0)->type;  // [.., L, .., d/2]
    auto ang = outerAngles(a1->angle);
    Value half;
    half.type = x->type;
    half.type.dims.back() = Dim(x->type.dims.back().value() / 2);
    const Op *m = producedBy(sub->input(0), "Mul");
    const Value *trigOperand =
        m->input(0)->producer && m->input(0)->producer->kind == kind::Slice ? m->input(1) : m->input(0);
    int seq = seqAxisOf(*trigOperand, half);
    (void)ht;
    if (!ang || !seq || !emitRope(g, r, x, *ang, true, seq, shared)) continue;
    ++fused;
  }
  if (fused) {
    g.eraseDeadOps();
    g.topoSort();  // a shared Positions may sit after a later rotation
    // RoPE types its result as x: lengths shape inference had lost (a float
    // Range's '?') are known again downstream.
    inferGraphTypes(g);
  }
  return fused;
}

// ---- fuse-attention ----
//
// Anchored on each Softmax over the last axis. Backwards from its input run
// the score modifiers (Mul/Div by scalar constants, additive masks, Where with
// a huge negative fill, float Casts) to a MatMul(Q', K'); forwards, the
// softmax feeds a MatMul(P, V'). Q', K' and V' are followed back through data
// movement, RoPE, scalar scales and casts to their [B, L, E] (or seq-first
// [L, B, E]) sources, and the composed index map (AttentionLayout.h) must be
// exactly the head split: heads [B, H, L, d] or bmm's [B*H, L, d] of a run of
// E, k and v possibly read by groups of query heads (GQA, kv_heads). The
// output is followed forward to the value whose layout is the head merge.
// Masks must prove causal for every length (MaskProof.h) or are carried as the
// additive mask operand. Anything else declines, with a reason.

using layout::Atom;
using layout::Layout;

bool scalarConst(const Value *v, double &x) {
  const Tensor *t = constantOf(v);
  if (!t || t->numel() != 1 || t->dtype() == DType::Bool) return false;
  x = t->getDouble(0);
  return true;
}

bool isFloatCast(const Op *o) {
  return o && o->kind == kind::Cast && isFloat(o->output()->type.dtype) && isFloat(o->input(0)->type.dtype);
}

bool isUnit(const Dim &d) {
  return d.isConstant() && d.value() == 1;
}

struct ScoreMask {
  enum Kind { Additive, FillWhere, KeepWhere } kind;
  Value *value;      // the mask, or the Where's condition
  double after = 1;  // the scale applied to the scores after it
  double fill = 0;   // a Where's fill value
  int64_t rank = 0;  // of the scores it applies to: 4 on [B, H, Lq, Lk] views of bmm scores
};

// A Reshape that regroups only the leading (batch, head) dims of [.., Lq, Lk]
// scores, e.g. bmm's [B*H, Lq, Lk] viewed as [B, H, Lq, Lk]: row-major order
// keeps each (batch-head, i, j) element in place, so the scale and masks
// after it act on the same elements as before it.
bool regroupsLeadingDims(const Op &o) {
  const TensorType &a = o.input(0)->type, &b = o.output()->type;
  if (!a.ranked || !b.ranked || a.rank() < 3 || b.rank() < 3 || a.dtype != b.dtype) return false;
  if (a.dims[a.rank() - 1] != b.dims[b.rank() - 1] || a.dims[a.rank() - 2] != b.dims[b.rank() - 2])
    return false;
  Dim pa(1), pb(1);
  for (size_t i = 0; i + 2 < a.rank(); ++i) pa = pa * a.dims[i];
  for (size_t i = 0; i + 2 < b.rank(); ++i) pb = pb * b.dims[i];
  return !pa.isUnknown() && pa == pb;
}

// The score modifiers between the product and the softmax.
struct Scores {
  Op *product = nullptr;
  double scale = 1;
  std::vector<ScoreMask> masks;
};

// One operand of the products: the heads as a layout of their source.
struct Side {
  Value *source = nullptr;
  Layout layout;
  double scale = 1;
  const Op *rope = nullptr;  // a RotaryEmbedding on the way
  int ropeSeq = -1;          // the source axis that was its sequence axis
  int64_t ropeWidth = 0;     // partial RoPE: the first ropeWidth features of each head (0: all)
};

// Partial RoPE (GPT-NeoX's rotary_pct, Phi, GPT-J's rotary_dim):
// concat(RoPE(y[.., :r]), y[.., r:]) on the last axis rotates the first r
// features of each head and passes the others through. The RoPE may run in
// another axis order, between a Transpose and its inverse that keep the last
// axis (GPT-J rotates [B, L, H, d] as [B, H, L, d]).
struct PartialRope {
  const Op *rope;
  Value *y;
  int64_t width;   // r
  size_t seqAxis;  // the axis of y that is the RoPE's sequence axis
};

std::optional<PartialRope> partialRopeOf(const Op *o) {
  if (!o || o->kind != kind::Concat || o->inputs.size() != 2 || !concatOnLastAxis(*o)) return std::nullopt;
  const Op *rope = producedBy(o->input(0), "RotaryEmbedding");
  const Op *into = nullptr;  // the Transpose into the RoPE, if any
  if (!rope) {
    const Op *out = producedBy(o->input(0), "Transpose");
    rope = out ? producedBy(out->input(0), "RotaryEmbedding") : nullptr;
    into = rope ? producedBy(rope->input(0), "Transpose") : nullptr;
    if (!into || !out->hasAttr("perm") || !into->hasAttr("perm")) return std::nullopt;
    std::vector<int64_t> p = into->getInts("perm"), q = out->getInts("perm");
    int64_t n = static_cast<int64_t>(p.size());
    if (n < 2 || static_cast<int64_t>(q.size()) != n || p[n - 1] != n - 1) return std::nullopt;
    for (int64_t i = 0; i < n; ++i)
      if (p[i] < 0 || p[i] >= n || q[p[i]] != i) return std::nullopt;
  }
  if (!rope) return std::nullopt;
  const Op *head = (into ? into : rope)->input(0)->producer;
  const Op *rest = o->input(1)->producer;
  if (!head || head->kind != kind::Slice || head->outputs.size() != 1) return std::nullopt;
  Value *y = head->input(0);
  const TensorType &rt = head->output()->type;
  if (!y->type.ranked || !rt.ranked || rt.rank() != y->type.rank()) return std::nullopt;
  const Dim &d = y->type.dims.back(), &r = rt.dims.back();
  if (!d.isConstant() || !r.isConstant() || r.value() <= 0 || r.value() >= d.value() || r.value() % 2)
    return std::nullopt;
  // head = y[.., 0:r] (its result is r wide), rest = y[.., r:d]
  if (lastAxisSliceFrom(head, y, 1, r.value()) != 0 || lastAxisSliceFrom(rest, y, 1, d.value()) != r.value())
    return std::nullopt;
  size_t n = rt.rank();
  return PartialRope{rope, y, r.value(), into ? static_cast<size_t>(into->getInts("perm")[n - 2]) : n - 2};
}

// Partial RoPE as a full one, for Attention's RoPE over all d features: the
// pairs past r get frequency 0 (cos 1, sin 0: unchanged, exactly), and for
// rotate-half the features of each head are permuted so that its pairs
// (i, i + d/2) are the partial rotation's (i, i + r/2) for i < r/2 and
// pass-through pairs after. q k^T sums over the features, so permuting q's
// and k's alike leaves the scores unchanged. Returns the permutation of one
// head's features (new index -> old) for rotate-half; interleaved pairs
// (2i, 2i + 1) need none.
std::vector<int64_t> partialRopePermutation(int64_t d, int64_t r) {
  std::vector<int64_t> perm;
  int64_t pass = (d - r) / 2;
  for (int64_t j = 0; j < r / 2; ++j) perm.push_back(j);
  for (int64_t j = 0; j < pass; ++j) perm.push_back(r + j);
  for (int64_t j = 0; j < r / 2; ++j) perm.push_back(r / 2 + j);
  for (int64_t j = 0; j < pass; ++j) perm.push_back(r + pass + j);
  return perm;
}

// What a head layout proves.
struct HeadSplit {
  int seq = 1;         // source axis of the sequence: [B, L, E] (1) or [L, B, E] (0)
  int64_t heads = 1;   // distinct heads read
  int64_t repeat = 1;  // each read by this many consecutive heads (GQA)
  int64_t d = 0;       // head size
  int64_t offset = 0;  // the heads' start in E
  int64_t stride = 0;  // from one head to the next in E: d, or more for heads packed with others
                       // (GPT-NeoX's [H, 3*d] per-head q, k, v)
};

class AttentionFuser {
 public:
  explicit AttentionFuser(Graph &g) : g_(g) {
    for (const auto &o : g.ops())
      for (Value *in : o->inputs)
        if (in) users_[in].push_back(o.get());
  }

  // Fuses the attention around `softmax`; false (and why()) if it does not prove out.
  bool fuse(Op *softmax);
  // The first reason the proof stopped: what was found, and what the stage
  // it stopped at expected (for `etac opt --remarks`).
  const std::string &why() const { return why_; }
  const std::string &expected() const { return expected_; }
  // The ops of the chain seen so far: the Softmax, the score and the output
  // products.
  const std::vector<const Op *> &chain() const { return chain_; }

 private:
  bool fail(const std::string &why, const std::string &expected = "") {
    if (why_.empty()) {
      why_ = why;
      expected_ = expected.empty() ? stage_ : expected;
    }
    return false;
  }

  // v is read by exactly one op and is not a graph output.
  bool singleUse(const Value *v) const {
    auto it = users_.find(v);
    return it != users_.end() && it->second.size() == 1 && !g_.isGraphOutput(v);
  }
  Op *soleUser(const Value *v) const { return singleUse(v) ? users_.at(v)[0] : nullptr; }

  bool walkScores(Value *v, double after, Scores &s);
  bool traceSide(Value *head, Side &side);
  std::optional<HeadSplit> splitOf(const Side &s, bool transposed, const char *what);
  bool proveMask(const ScoreMask &m, const Value &scores, bool &causal, Value *&operand);
  Value *operandOf(const Side &s, const HeadSplit &h, Op *before, const std::vector<int64_t> *perm = nullptr);
  Value *gatheredLinear(Value *x, const std::vector<int64_t> &idx, const TensorType &t, Op *before);
  Value *constant(const Tensor &t, const std::string &hint, Op *before) {
    return g_.addOp("Constant", {}, {{"value", t}}, {{hint, t.type()}}, before)->output();
  }

  Graph &g_;
  std::map<const Value *, std::vector<Op *>> users_;
  std::map<const Value *, Value *> batchFirst_;
  std::string why_, expected_;
  std::string stage_;  // what the proof expects at the step it is at
  std::vector<const Op *> chain_;
};

bool AttentionFuser::walkScores(Value *v, double after, Scores &s) {
  Op *o = v->producer;
  if (!o) return fail("the scores come from a graph input");
  if (!singleUse(v)) return fail("score value %" + v->name + " has other uses");
  double c;
  if (isFloatCast(o)) return walkScores(o->input(0), after, s);
  if (o->kind == kind::Mul) {
    for (int side = 0; side < 2; ++side)
      if (scalarConst(o->input(1 - side), c)) {
        s.scale *= c;
        return walkScores(o->input(side), after * c, s);
      }
    const Value *by = constantOf(o->input(1)) || !o->input(0)->producer ? o->input(0) : o->input(1);
    return fail("Mul by '" + by->name + "' (" +
                    (by->producer ? by->producer->kind : std::string("graph input")) +
                    "), not a constant scalar",
                "a constant scale");
  }
  if (o->kind == kind::Div) {
    if (!scalarConst(o->input(1), c) || c == 0)
      return fail("Div by '" + o->input(1)->name + "', not a nonzero constant scalar", "a constant scale");
    s.scale /= c;
    return walkScores(o->input(0), after / c, s);
  }
  if (o->kind == kind::Add) {
    // Either operand may be the scores. If neither walks, the reason given is
    // the one of the operand of the sum's full type (a mask usually broadcasts).
    std::string saved = why_, savedExpected = expected_, firstWhy, firstExpected;
    for (int side = 0; side < 2; ++side) {
      Scores t = s;
      t.masks.push_back({ScoreMask::Additive, o->input(1 - side), after, 0, rankOf(*v)});
      if (walkScores(o->input(side), after, t)) {
        s = t;
        return true;
      }
      if (side == 0) {
        firstWhy = why_, firstExpected = expected_;
        why_ = saved, expected_ = savedExpected;
      }
    }
    if (o->input(0)->type == v->type || o->input(1)->type != v->type)
      why_ = firstWhy, expected_ = firstExpected;
    return false;
  }
  if (o->kind == kind::Where) {
    if (scalarConst(o->input(1), c)) {
      s.masks.push_back({ScoreMask::FillWhere, o->input(0), after, c, rankOf(*v)});
      return walkScores(o->input(2), after, s);
    }
    if (scalarConst(o->input(2), c)) {
      s.masks.push_back({ScoreMask::KeepWhere, o->input(0), after, c, rankOf(*v)});
      return walkScores(o->input(1), after, s);
    }
    return fail("a Where on the scores without a scalar fill");
  }
  if (o->kind == kind::Reshape && regroupsLeadingDims(*o)) return walkScores(o->input(0), after, s);
  if (o->kind == kind::MatMul) {
    s.product = o;
    chain_.push_back(o);
    return true;
  }
  return fail("the softmax input comes from " + o->describe() + ", not a product of q and k");
}

bool AttentionFuser::traceSide(Value *head, Side &side) {
  // Back to the source, then the layout forwards from it.
  std::vector<std::pair<const Op *, Value *>> chain;  // (op, its result on the path)
  Value *v = head;
  double c;
  while (v->producer) {
    const Op *o = v->producer;
    Value *next = nullptr;
    if (layout::isMovement(*o) || isFloatCast(o) || o->kind == kind::RotaryEmbedding)
      next = o->input(0);
    else if (auto pr = partialRopeOf(o))
      next = pr->y;
    else if (o->kind == kind::Mul && scalarConst(o->input(1), c))
      next = o->input(0);
    else if (o->kind == kind::Mul && scalarConst(o->input(0), c))
      next = o->input(1);
    else if (o->kind == kind::Div && scalarConst(o->input(1), c))
      next = o->input(0);
    if (!next) break;
    chain.push_back({o, v});
    v = next;
  }
  side.source = v;
  const TensorType &t = v->type;
  if (!t.ranked || t.rank() != 3)
    return fail("head tensor %" + head->name + " comes from %" + v->name + " (" + t.str() +
                "), not a [B, L, E] activation");
  side.layout = Layout::identity(t.dims);
  for (auto it = chain.rbegin(); it != chain.rend(); ++it) {
    const Op *o = it->first;
    auto partial = partialRopeOf(o);
    if (o->kind == kind::RotaryEmbedding || partial) {
      const Layout &l = side.layout;
      size_t r = l.axes.size(), seq = partial ? partial->seqAxis : r - 2;
      if (side.rope || r < 2 || seq + 1 >= r || l.axes[r - 1].size() != 1 || l.axes[r - 1][0].src != 2 ||
          l.axes[seq].size() != 1 || l.axes[seq][0].src == 2)
        return fail("a RotaryEmbedding not over [.., L, d] of one head (" + o->describe() + ")");
      side.rope = partial ? partial->rope : o;
      side.ropeWidth = partial ? partial->width : 0;
      side.ropeSeq = l.axes[seq][0].src;
      continue;
    }
    if (o->kind == kind::Mul || o->kind == kind::Div) {
      scalarConst(o->input(o->kind == kind::Mul && constantOf(o->input(0)) ? 0 : 1), c);
      side.scale = o->kind == kind::Mul ? side.scale * c : side.scale / c;
      continue;
    }
    if (o->kind == kind::Cast) continue;
    std::string why;
    auto l = layout::apply(side.layout, *o, *it->second, why);
    if (!l) return fail("head tensor %" + head->name + ": " + why + " (" + o->describe() + ")");
    side.layout = *l;
  }
  return true;
}

std::optional<HeadSplit> AttentionFuser::splitOf(const Side &s, bool transposed, const char *what) {
  auto no = [&](const std::string &why) {
    fail(std::string(what) + " heads: " + why);
    return std::nullopt;
  };
  const Layout &l = s.layout;
  size_t r = l.axes.size();
  if (r != 3 && r != 4) return no("rank " + std::to_string(r) + ", expected [B, H, L, d] or [B*H, L, d]");
  const std::vector<Dim> &src = l.srcDims;
  size_t dAxis = transposed ? r - 2 : r - 1, lAxis = transposed ? r - 1 : r - 2;
  const auto &da = l.axes[dAxis], &la = l.axes[lAxis];
  HeadSplit h;
  if (da.size() != 1 || da[0].src != 2 || da[0].stride != 1 || !da[0].size.isConstant())
    return no("the head dim is not a run of the source's feature axis");
  h.d = da[0].size.value();
  if (la.size() == 1 && la[0].src >= 0 && la[0].src < 2 && la[0].stride == 1 && la[0].size == src[la[0].src])
    h.seq = la[0].src;
  else if (la.empty() && isUnit(src[1]))
    h.seq = 1;
  else
    return no("the sequence axis is not the source's sequence");
  int batch = 1 - h.seq;
  std::vector<Atom> lead;
  for (size_t a = 0; a < r; ++a)
    if (a != dAxis && a != lAxis) lead.insert(lead.end(), l.axes[a].begin(), l.axes[a].end());
  size_t i = 0;
  if (!isUnit(src[batch])) {
    if (lead.empty() || !(lead[0] == Atom{batch, src[batch], 1}))
      return no("the batch is not the leading axis");
    i = 1;
  }
  h.stride = h.d;
  if (i < lead.size() && lead[i].src == 2 && lead[i].stride >= h.d && lead[i].size.isConstant()) {
    h.stride = lead[i].stride;
    h.heads = lead[i++].size.value();
  }
  if (i < lead.size() && lead[i].src < 0 && lead[i].size.isConstant()) h.repeat = lead[i++].size.value();
  if (i != lead.size()) return no("the heads are not a run of the feature axis split by the head size");
  if (l.offset[0] || l.offset[1]) return no("a slice of the batch or the sequence");
  h.offset = l.offset[2];
  if (!src[2].isConstant() || h.offset + (h.heads - 1) * h.stride + h.d > src[2].value())
    return no("a feature axis of unknown size");
  if (s.rope && s.ropeSeq != h.seq) return no("RoPE along another axis than the sequence");
  return h;
}

bool AttentionFuser::proveMask(const ScoreMask &m, const Value &scores, bool &causal, Value *&operand) {
  std::string why;
  auto a = mask::evaluate(m.value, why);
  const TensorType &mt = m.value->type, &st = scores.type;
  size_t sr = st.rank();
  Dim lq = st.dims[sr - 2], lk = st.dims[sr - 1];
  bool square =
      mt.ranked && mt.rank() >= 2 && lq == lk && mt.dims[mt.rank() - 1] == lk && mt.dims[mt.rank() - 2] == lq;
  if (a && square) {
    mask::Causal region = mask::causalRegion(*a);
    double huge = mask::kHugeNegative;
    bool proven = false;
    if (m.kind == ScoreMask::Additive && !a->boolean) {
      double future = region == mask::Causal::Future ? a->tv : a->fv,
             past = region == mask::Causal::Future ? a->fv : a->tv;
      proven = region != mask::Causal::No && past == 0 && future * m.after <= huge;
    } else if (m.kind != ScoreMask::Additive && a->boolean) {
      // The condition's value on the future positions: the fill goes there.
      double future = region == mask::Causal::Future ? a->tv : a->fv,
             past = region == mask::Causal::Future ? a->fv : a->tv;
      bool fillFuture = m.kind == ScoreMask::FillWhere ? future != 0 && past == 0 : future == 0 && past != 0;
      proven = region != mask::Causal::No && fillFuture && m.fill * m.after <= huge;
    }
    if (proven) {
      causal = true;
      return true;
    }
  }
  if (a && !a->select && a->a.isConstant() && a->a.c0 == 0 && m.kind == ScoreMask::Additive)
    return true;  // + 0
  if (m.kind == ScoreMask::Additive && m.after == 1 && !operand && mt.ranked && mt.dtype == st.dtype &&
      mt.rank() <= 4) {
    // An explicit mask: Attention broadcasts it to [B, H, Lq, Lk]; bmm scores
    // [B*H, Lq, Lk] can take only one without a leading dim.
    bool ok = m.rank == 4 || mt.rank() <= 2 || isUnit(mt.dims[mt.rank() - 3]);
    for (size_t i = 0; ok && i + 3 < mt.rank(); ++i) ok = isUnit(mt.dims[i]);
    if (ok) {
      operand = m.value;
      return true;
    }
  }
  return fail("mask %" + m.value->name + " is not proven causal (" + (why.empty() ? "not j > i" : why) +
              ") and cannot be the additive mask operand");
}

// The [B, L, heads*d] operand a head split reads: the source, batch-first, its
// feature axis sliced to the heads, or gathered when the heads are strided
// or their features permuted (`perm`: new index -> old within a head).
Value *AttentionFuser::operandOf(const Side &s, const HeadSplit &h, Op *before,
                                 const std::vector<int64_t> *perm) {
  int64_t width = h.heads * h.d;
  Value *x = s.source;
  if (h.seq == 0) {  // one batch-first copy per source (packed q/k/v share it)
    Value *&bf = batchFirst_[x];
    if (!bf) {
      TensorType t = x->type;
      std::swap(t.dims[0], t.dims[1]);
      bf = g_.addOp("Transpose", {x}, {{"perm", std::vector<int64_t>{1, 0, 2}}}, {{x->name + ".bf", t}},
                    before)
               ->output();
    }
    x = bf;
  }
  if (h.stride != h.d || perm) {
    std::vector<int64_t> idx;
    for (int64_t i = 0; i < h.heads; ++i)
      for (int64_t j = 0; j < h.d; ++j) idx.push_back(h.offset + i * h.stride + (perm ? (*perm)[j] : j));
    TensorType t = x->type;
    t.dims[2] = width;
    if (Value *lin = gatheredLinear(x, idx, t, before)) return lin;
    Value *i = constant(Tensor::fromVector<int64_t>(DType::I64, {width}, idx), x->name + ".idx", before);
    return g_.addOp("Gather", {x, i}, {{"axis", int64_t{2}}}, {{x->name + ".heads", t}}, before)->output();
  }
  if (h.offset != 0 || x->type.dims[2] != Dim(width)) {
    TensorType t = x->type;
    t.dims[2] = width;
    auto i64 = [&](int64_t v) {
      return constant(Tensor::fromVector<int64_t>(DType::I64, {1}, {v}), x->name + ".b", before);
    };
    x = g_.addOp("Slice", {x, i64(h.offset), i64(h.offset + width), i64(2)}, {}, {{x->name + ".heads", t}},
                 before)
            ->output();
  }
  return x;
}

// Gather(Linear(x, W, b), idx, last axis) = Linear(x, W[:, idx], b[idx]): the
// heads' columns of a constant-weight product whose only readers are data
// movement and Shape (normally just the head splits fused here, so the product dies and
// its columns are computed once). Null if the source is no such Linear.
Value *AttentionFuser::gatheredLinear(Value *x, const std::vector<int64_t> &idx, const TensorType &t,
                                      Op *before) {
  const Op *lin = producedBy(x, "Linear");
  if (!lin || lin->inputs.size() < 2 || x->type.rank() != 3) return nullptr;
  const Tensor *w = constantOf(lin->input(1));
  const Tensor *b = lin->inputs.size() > 2 && lin->input(2) ? constantOf(lin->input(2)) : nullptr;
  if (!w || w->dtype() != DType::F32 || w->rank() != 2 || (lin->inputs.size() > 2 && lin->input(2) && !b))
    return nullptr;
  if (b && (b->dtype() != DType::F32 || b->rank() != 1)) return nullptr;
  auto it = users_.find(x);
  if (it == users_.end() || g_.isGraphOutput(x)) return nullptr;
  for (const Op *u : it->second)  // a Shape reads only the type (the view's target shape)
    if (!layout::isMovement(*u) && u->kind != kind::Shape) return nullptr;
  int64_t k = w->dim(0), n = w->dim(1), m = static_cast<int64_t>(idx.size());
  Tensor wg(DType::F32, {k, m});
  for (int64_t r = 0; r < k; ++r)
    for (int64_t c = 0; c < m; ++c) wg.data<float>()[r * m + c] = w->data<float>()[r * n + idx[c]];
  std::vector<Value *> ins{lin->input(0), constant(wg, lin->input(1)->name + ".heads", before)};
  if (b) {
    Tensor bg(DType::F32, {m});
    for (int64_t c = 0; c < m; ++c) bg.data<float>()[c] = b->data<float>()[idx[c]];
    ins.push_back(constant(bg, lin->input(2)->name + ".heads", before));
  }
  return g_.addOp("Linear", ins, {}, {{x->name + ".heads", t}}, before)->output();
}

// Constant heads [B, H, L, d] (or [B*H, L, d]) as the [B, L, H*d] that
// Attention reads.
Tensor mergedHeads(const Tensor &t, int64_t h) {
  int64_t r = static_cast<int64_t>(t.rank()), l = t.dim(r - 2), d = t.dim(r - 1), b = t.numel() / (h * l * d);
  Tensor out(t.dtype(), {b, l, h * d});
  size_t es = dtypeSize(t.dtype());
  const char *src = static_cast<const char *>(t.raw());
  char *dst = static_cast<char *>(out.raw());
  for (int64_t ib = 0; ib < b; ++ib)
    for (int64_t ih = 0; ih < h; ++ih)
      for (int64_t il = 0; il < l; ++il)
        std::memcpy(dst + (((ib * l + il) * h + ih) * d) * es, src + (((ib * h + ih) * l + il) * d) * es,
                    d * es);
  return out;
}

// The types `kind` infers for these operands and attributes, or nullopt.
std::optional<TensorType> probeType(const std::string &kind, const std::vector<Value *> &inputs,
                                    const std::map<std::string, Attribute> &attrs) {
  Op probe;
  probe.kind = kind;
  probe.attrs = attrs;
  probe.inputs = inputs;
  Value out;
  out.name = "probe";
  probe.outputs = {&out};
  try {
    return inferOpTypes(probe).at(0);
  } catch (const Error &) {
    return std::nullopt;
  }
}

bool AttentionFuser::fuse(Op *softmax) {
  why_.clear();
  chain_ = {softmax};
  stage_ = "softmax over the last axis of [B, H, Lq, Lk] or [B*H, Lq, Lk] scores";
  const Value *probsV = softmax->output();
  int64_t rank = rankOf(*probsV);
  if (!isLastAxis(softmax->getInt("axis", -1), rank))
    return fail("axis " + std::to_string(softmax->getInt("axis", -1)) + " of rank " + std::to_string(rank),
                "softmax over the last (key) axis");
  if (rank != 3 && rank != 4) return fail("softmax of rank " + std::to_string(rank) + ", expected 3 or 4");
  Scores sc;
  stage_ = "scores q k^T through float casts, constant scalar scales and masks";
  if (!walkScores(softmax->input(0), 1, sc)) return false;
  Op *qk = sc.product;
  // The product with v, after float casts of the probabilities.
  Value *p = softmax->output();
  Op *pv = soleUser(p);
  while (pv && isFloatCast(pv)) pv = soleUser(p = pv->output());
  stage_ = "the probabilities multiplied by v alone";
  if (pv) chain_.push_back(pv);
  if (!pv || pv->kind != kind::MatMul || pv->input(0) != p)
    return fail("the probabilities are not only multiplied by v");

  Value *qHeads = qk->input(0);
  const Tensor *constQ = constantOf(qHeads);
  Side q, k, v;
  std::optional<HeadSplit> qs, ks, vs;
  auto headStage = [&](const char *what) {
    stage_ =
        std::string(what) +
        " heads split from a [B, L, E] or [L, B, E] activation (movement, RoPE, float casts, scalar scales)";
  };
  headStage("k");
  if (!traceSide(qk->input(1), k) || !(ks = splitOf(k, true, "k"))) return false;
  headStage("v");
  if (!traceSide(pv->input(1), v) || !(vs = splitOf(v, false, "v"))) return false;
  headStage("q");
  if (constQ && (constQ->rank() == 4 || constQ->rank() == 3)) {
    // The decoder's learned queries fold to constant heads [B, H, Lq, d] or
    // bmm's [B*H, Lq, d] (H from k).
    int64_t h = constQ->rank() == 4 ? constQ->dim(1) : ks->heads * ks->repeat;
    if (constQ->rank() == 3 && constQ->dim(0) % h)
      return fail("constant q of " + std::to_string(constQ->dim(0)) + " rows for " + std::to_string(h) +
                  " heads");
    qs = HeadSplit{1, h, 1, constQ->dim(constQ->rank() - 1), 0};
  } else {
    constQ = nullptr;
    if (!traceSide(qHeads, q) || !(qs = splitOf(q, false, "q"))) return false;
  }
  stage_ = "q, k and v heads that agree (k and v heads repeated to q's for grouped-query attention)";
  if (qs->repeat != 1) return fail("q heads are broadcast");
  if (ks->heads != vs->heads || ks->repeat != vs->repeat) return fail("k and v split into different heads");
  if (ks->heads * ks->repeat != qs->heads)
    return fail("q has " + std::to_string(qs->heads) + " heads, k and v " + std::to_string(ks->heads) +
                " x " + std::to_string(ks->repeat));
  if (qs->d != ks->d) return fail("q and k head sizes differ");
  if (!constQ && qs->seq != ks->seq) return fail("q and k differ in batch/sequence order");
  if (ks->seq != vs->seq) return fail("k and v differ in batch/sequence order");
  if (k.source != v.source && ks->seq != vs->seq) return fail("k and v layouts differ");
  int64_t heads = qs->heads, kvHeads = ks->heads;
  double scale = sc.scale * q.scale * k.scale * v.scale;
  if (!(scale > 0) || !std::isfinite(scale))
    return fail("the score scale " + std::to_string(scale), "a finite positive scale");
  stage_ = "RoPE on q and k alone, by the same positions and frequencies";
  if (v.rope) return fail("RoPE on v");
  if (static_cast<bool>(q.rope) != static_cast<bool>(k.rope)) return fail("RoPE on only one of q and k");
  if (q.rope && (q.rope->input(1) != k.rope->input(1) || q.rope->input(2) != k.rope->input(2) ||
                 q.rope->getInt("interleaved", 0) != k.rope->getInt("interleaved", 0)))
    return fail("q and k rotated by different angles");
  if (q.ropeWidth != k.ropeWidth)
    return fail("q and k rotate different widths (" + std::to_string(q.ropeWidth) + " and " +
                std::to_string(k.ropeWidth) + ")");
  if (q.ropeWidth) {
    const Tensor *f = constantOf(q.rope->input(2));
    if (!f || f->numel() != q.ropeWidth / 2 || !isFloat(f->dtype()))
      return fail("partial RoPE with frequencies %" + q.rope->input(2)->name + " that are not a constant [" +
                      std::to_string(q.ropeWidth / 2) + "]",
                  "constant frequencies for a partial RoPE");
  }

  bool causal = false;
  Value *maskOperand = nullptr;
  stage_ = "masks proven causal from their constants, or one additive mask operand";
  for (const ScoreMask &m : sc.masks)
    if (!proveMask(m, *qk->output(), causal, maskOperand)) return false;

  // Forward to the head merge: [B, L, H*dv] or [L, B, H*dv] (or those flattened).
  stage_ = "the output heads merged back to [B, L, H*dv] or [L, B, H*dv]";
  const TensorType &ot = pv->output()->type;
  if (!ot.ranked || ot.rank() != static_cast<size_t>(rank))
    return fail("the output product is not of the scores' rank");
  int64_t dv = vs->d;
  Layout ol;
  ol.srcDims = {Dim::unknown(), Dim(heads), Dim::unknown(), Dim(dv)};
  ol.offset.assign(4, 0);
  if (rank == 4) {
    ol.srcDims[0] = ot.dims[0];
    ol.srcDims[2] = ot.dims[2];
    ol = Layout::identity(ol.srcDims);
  } else {
    Dim b = ot.dims[0].divExact(heads);
    if (b.isUnknown()) return fail("bmm heads of unknown batch");
    ol.srcDims[0] = b;
    ol.srcDims[2] = ot.dims[1];
    ol.axes = {{{0, b, 1}, {1, Dim(heads), 1}}, {{2, ot.dims[1], 1}}, {{3, Dim(dv), 1}}};
    for (auto &ax : ol.axes) {
      std::vector<Atom> kept;
      for (const Atom &a : ax)
        if (!isUnit(a.size)) kept.push_back(a);
      ax = kept;
    }
  }
  auto merged = [&](const Layout &l, bool &seqFirst) {
    if (l.axes.empty()) return false;
    std::vector<Atom> last = l.axes.back(), want;
    if (heads > 1) want.push_back({1, Dim(heads), 1});
    want.push_back({3, Dim(dv), 1});
    if (last != want) return false;
    std::vector<Atom> lead, bf, sf;
    for (size_t a = 0; a + 1 < l.axes.size(); ++a)
      lead.insert(lead.end(), l.axes[a].begin(), l.axes[a].end());
    Atom ba{0, l.srcDims[0], 1}, la{2, l.srcDims[2], 1};
    for (const Atom &a : {ba, la})
      if (!isUnit(a.size)) bf.push_back(a);
    sf.assign(bf.rbegin(), bf.rend());
    seqFirst = lead != bf;
    return lead == bf || lead == sf;
  };
  Value *end = pv->output();
  bool seqFirst = false;
  for (int steps = 0; !merged(ol, seqFirst); ++steps) {
    Op *next = soleUser(end);
    std::string why;
    if (steps > 8 || !next || !layout::isMovement(*next) || next->input(0) != end)
      return fail("the attention output %" + end->name + " is not merged back from heads");
    auto l = layout::apply(ol, *next, *next->output(), why);
    if (!l) return fail("output merge: " + why);
    ol = *l;
    end = next->output();
  }
  const TensorType &et = end->type;
  int symbolic = 0;
  for (const Dim &d : et.dims) symbolic += !d.isConstant();
  if (symbolic > 1 && et.rank() != 3) return fail("the merged output has more than one symbolic dim");

  // Build before `root` (the last op replaced) so every operand is defined.
  Op *root = end->producer;
  Value *qIn = nullptr;
  if (constQ) qIn = constant(mergedHeads(*constQ, heads), qHeads->name + ".merged", root);
  // Partial RoPE runs as a full one on permuted q and k features (partialRopePermutation).
  std::vector<int64_t> perm;
  if (q.rope && q.ropeWidth && !q.rope->getInt("interleaved", 0))
    perm = partialRopePermutation(qs->d, q.ropeWidth);
  const std::vector<int64_t> *qkPerm = perm.empty() ? nullptr : &perm;
  if (!constQ) qIn = operandOf(q, *qs, root, qkPerm);
  Value *kIn = operandOf(k, *ks, root, qkPerm);
  Value *vIn = !qkPerm && k.source == v.source && ks->offset == vs->offset && ks->stride == vs->stride &&
                       ks->seq == vs->seq
                   ? kIn
                   : operandOf(v, *vs, root);
  Value *invFreq = q.rope ? q.rope->input(2) : nullptr;
  if (q.rope && q.ropeWidth) {
    int64_t d = qs->d, r = q.ropeWidth;
    // The frequencies of the pass-through pairs are 0.
    const Tensor *f = constantOf(invFreq);
    Tensor padded(f->dtype(), {d / 2});
    for (int64_t j = 0; j < d / 2; ++j) padded.setDouble(j, j < r / 2 ? f->getDouble(j) : 0.0);
    invFreq = constant(padded, invFreq->name + ".padded", root);
  }
  std::map<std::string, Attribute> attrs{{"heads", heads}, {"scale", scale}, {"causal", int64_t{causal}}};
  if (kvHeads != heads) attrs["kv_heads"] = kvHeads;
  std::vector<Value *> ins{qIn, kIn, vIn};
  if (maskOperand || q.rope) ins.push_back(maskOperand);
  if (q.rope) {
    ins.push_back(q.rope->input(1));
    ins.push_back(invFreq);
    if (q.rope->getInt("interleaved", 0)) attrs["interleaved"] = int64_t{1};
  }
  auto at = probeType("Attention", ins, attrs);
  if (!at) return fail("the Attention op does not type-check", "an Attention op that type-checks");
  std::string name = end->name;
  bool out = g_.isGraphOutput(end);
  bool direct = !seqFirst && at->dims == et.dims;
  if (!out) g_.rename(end, name + ".fused");
  Value *res = g_.addOp("Attention", ins, attrs, {{direct ? name : name + ".attn", *at}}, root)->output();
  if (seqFirst) {
    TensorType t = res->type;
    std::swap(t.dims[0], t.dims[1]);
    res = g_.addOp("Transpose", {res}, {{"perm", std::vector<int64_t>{1, 0, 2}}}, {{name + ".sf", t}}, root)
              ->output();
  }
  if (res->type.dims != et.dims) {
    // Flattened: a Reshape to the end's dims (at most one of them symbolic, as -1).
    std::vector<int64_t> shape;
    for (const Dim &d : et.dims) shape.push_back(d.isConstant() ? d.value() : -1);
    Value *s = constant(Tensor::fromVector<int64_t>(DType::I64, {static_cast<int64_t>(shape.size())}, shape),
                        name + ".shape", root);
    res = g_.addOp("Reshape", {res, s}, {}, {{name, et}}, root)->output();
  }
  g_.replaceAllUsesWith(end, res);
  return true;
}

class FuseAttentionPass : public Pass {
 public:
  std::string name() const override { return "fuse-attention"; }
  std::string description() const override {
    return "Fuse multi-head attention (head split, RoPE, q k^T, scale, mask, softmax, @ v, merge) into "
           "Attention";
  }
  std::vector<std::string> establishes() const override { return {"attention-fused"}; }
  bool run(Graph &g) override {
    std::vector<Op *> softmaxes;
    for (const auto &o : g.ops())
      if (o->kind == kind::Softmax) softmaxes.push_back(o.get());
    size_t fused = 0;
    for (Op *s : softmaxes) {
      AttentionFuser f(g);  // fresh use lists: earlier fusions rewired values
      if (f.fuse(s))
        ++fused;
      else {
        lastDeclines_.push_back(s->output()->name + ": " + f.why());
        if (std::getenv("ETAC_DEBUG_ATTENTION"))
          std::fprintf(stderr, "fuse-attention: %s\n", lastDeclines_.back().c_str());
        remarkMissed("fuse-attention", f.chain(), "attention (MatMul -> [scale/mask] -> Softmax -> MatMul)",
                     f.expected(), f.why());
      }
    }
    if (fused) g.eraseDeadOps();
    return fused > 0;
  }
  std::vector<std::string> lastDeclines_;
};
}  // namespace

std::unique_ptr<Pass> createFuseRoPEPass() {
  struct RoPEPass : Pass {
    std::string name() const override { return "fuse-rope"; }
    std::string description() const override {
      return "Fuse RoPE (x*cos + rot(x)*sin, rotate-half or interleaved pairs, angles pos*inv_freq computed "
             "or "
             "gathered from cos/sin caches) into RotaryEmbedding";
    }
    bool run(Graph &g) override { return fuseRope(g) > 0; }
  };
  return std::make_unique<RoPEPass>();
}

std::unique_ptr<Pass> createFuseAttentionPass() {
  return std::make_unique<FuseAttentionPass>();
}

}  // namespace etac
