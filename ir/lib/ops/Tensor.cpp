// Data-movement op definitions (ONNX opset 13-17 semantics): Constant,
// Reshape, Transpose, Concat, Slice, Split, the Gathers and Scatters,
// Squeeze/Unsqueeze, Expand, Shape, Pad, TopK, ...
//
// The type functions are symbolic: dims flow through as affine expressions
// where the op allows it (Concat adds them, Slice by constants offsets them,
// Reshape cancels them). Exporters compute shapes at run time (Shape ->
// Gather -> Concat): the ops that make small integer tensors also derive
// their shape values (OpRegistry.h), and the ops that take a shape, bounds,
// sizes or a count read them, so such a shape is as good as a constant one,
// its entries symbolic. An operand of which even that is not known never is
// an error: the result gets the best partial type, ranked with unknown dims
// when the operand's length is static.
#include <algorithm>
#include <climits>
#include <cmath>
#include <numeric>
#include <set>
#include <string>
#include <vector>

#include "OpUtil.h"
#include "etac/ir/Error.h"

namespace etac {

using Dims = std::vector<Dim>;

// ---- shape rules shared with the kernels and the Nn family ----
namespace ops {

namespace {

// Slicing a symbolic dim by constants: exporters cut a dynamic dim at fixed
// offsets only where it is long enough for them (a token layout of 4 + 12
// fixed tokens before the free text has text_len >= 16), so a bound that is
// not provably outside the dim is taken to lie inside it: [16:] of text_len
// is text_len-16, not unknown. ONNX Runtime's symbolic shape inference does
// the same. A run that breaks the assumption fails the evaluator's type
// checks. Unknown dims stay unknown.

// Bounds take every symbol to be at least 1 (a dynamic dim such as a
// sequence length is never empty): lowerBound and provablyLE in OpUtil.h.

// x clamped into [lo, hi], x assumed inside unless provably not.
Dim clampDim(const Dim &x, const Dim &lo, const Dim &hi) {
  if (provablyLE(x, lo)) return lo;
  if (provablyLE(hi, x)) return hi;
  if (lo.isUnknown() || hi.isUnknown()) return Dim::unknown();
  return x;
}

// Exporters write INT_MAX / INT64_MAX (and the negatives) for "to the end of
// the dim"; beyond this, an index is past any dim we can meet.
constexpr int64_t kPastAnyDim = INT32_MAX;

// A Slice start or end on a dim of size d: negative counts from the end,
// then clamped into [lo, hi].
Dim sliceIndex(const Dim &d, int64_t v, const Dim &lo, const Dim &hi) {
  if (d.isConstant()) {
    int64_t x = v < 0 ? v + d.value() : v;
    return std::max(lo.value(), std::min(x, hi.value()));
  }
  if (v >= kPastAnyDim) return hi;
  if (v <= -kPastAnyDim) return lo;
  return clampDim(v < 0 ? d + Dim(v) : Dim(v), lo, hi);
}

// Number of steps of size `step` > 0 that fit in [0, span): ceil(span/step);
// a symbolic span is taken to be non-negative (see above).
Dim stepCount(const Dim &span, int64_t step) {
  if (span.isConstant()) return span.value() <= 0 ? 0 : (span.value() - 1) / step + 1;
  return span.divExact(step);
}

}  // namespace

// Slice of one dim: the effective start and the length, per ONNX's clamping
// rules (exact for constant dims, symbolic as explained above otherwise).
std::pair<Dim, Dim> sliceBounds(const Dim &dim, int64_t start, int64_t end, int64_t step) {
  if (dim.isConstant() && dim.value() == 0) return {Dim(0), Dim(0)};
  if (step > 0) {
    Dim s = sliceIndex(dim, start, 0, dim), e = sliceIndex(dim, end, 0, dim);
    return {s, stepCount(e - s, step)};
  }
  // Stepping backwards: start in [0, dim-1], end in [-1, dim-1].
  Dim s = sliceIndex(dim, start, 0, dim - 1), e = sliceIndex(dim, end, -1, dim - 1);
  return {s, stepCount(s - e, -step)};
}

std::pair<Dim, Dim> sliceBoundsSymbolic(const Dim &dim, const Dim &start, const Dim &end, int64_t step) {
  if (start.isConstant() && end.isConstant()) return sliceBounds(dim, start.value(), end.value(), step);
  if (dim.isConstant() && dim.value() == 0) return {Dim(0), Dim(0)};
  // A symbolic bound counts from the start when it is provably >= 0, from the
  // end when provably < 0; then it is clamped like a constant one.
  auto index = [&](const Dim &v, const Dim &lo, const Dim &hi) {
    if (v.isConstant()) return sliceIndex(dim, v.value(), lo, hi);
    if (provablyLE(0, v)) return clampDim(v, lo, hi);
    if (provablyLE(v, -1)) return clampDim(dim + v, lo, hi);
    return Dim::unknown();
  };
  if (step > 0) {
    Dim s = index(start, 0, dim), e = index(end, 0, dim);
    return {s, stepCount(e - s, step)};
  }
  Dim s = index(start, 0, dim - 1), e = index(end, -1, dim - 1);
  return {s, stepCount(s - e, -step)};
}

// Element count of Range: max(ceil((limit - start) / delta), 0).
int64_t rangeLength(const Tensor &start, const Tensor &limit, const Tensor &delta) {
  if (isFloat(start.dtype())) {
    double s = start.getDouble(0), l = limit.getDouble(0), d = delta.getDouble(0);
    check(d != 0, "delta must not be zero");
    return std::max<int64_t>(0, static_cast<int64_t>(std::ceil((l - s) / d)));
  }
  int64_t s = start.getInt(0), l = limit.getInt(0), d = delta.getInt(0);
  check(d != 0, "delta must not be zero");
  int64_t span = l - s, n = span / d;
  if (span % d != 0 && (span < 0) == (d < 0)) ++n;  // ceil of an exact quotient
  return std::max<int64_t>(0, n);
}

// The [start, end) dims that Shape returns, its attributes clamped to the rank.
std::pair<int64_t, int64_t> shapeOpRange(const Op &op, int64_t rank) {
  auto clampToRank = [rank](int64_t v) { return std::clamp<int64_t>(v < 0 ? v + rank : v, 0, rank); };
  int64_t start = clampToRank(op.getInt("start", 0));
  int64_t end = op.hasAttr("end") ? clampToRank(op.getInt("end")) : rank;
  return {start, std::max(start, end)};
}

}  // namespace ops

namespace {

using namespace ops;

// ---- helpers ----

bool isIndexType(DType t) {
  return t == DType::I32 || t == DType::I64;
}

void requireIndices(InferContext &c, size_t i, const char *what) {
  if (c.has(i) && !isIndexType(c.in(i).dtype))
    c.error(std::string(what) + " must be i32 or i64, got " + c.in(i).str());
}

void requireSingleElement(InferContext &c, size_t i, const char *what) {
  if (!c.has(i) || !c.in(i).ranked) return;
  for (const Dim &d : c.in(i).dims)
    if (d.isConstant() && d.value() != 1)
      c.error(std::string(what) + " must be a scalar, got " + c.in(i).str());
}

// An integer operand listing one value per dim or axis (shape, repeats,
// pads, axes, ...): checks it is 1-D, returns its length when static.
std::optional<int64_t> listLength(InferContext &c, size_t i, const char *what) {
  if (!c.has(i)) return std::nullopt;
  requireIndices(c, i, what);
  const TensorType &t = c.in(i);
  if (!t.ranked) return std::nullopt;
  if (t.rank() != 1) c.error(std::string(what) + " must be 1-D, got " + t.str());
  if (!t.dims[0].isConstant()) return std::nullopt;
  return t.dims[0].value();
}

// A result whose dims a non-constant operand decides: only its rank may be
// known. That rank comes from an operand's length, which a hostile model can
// make anything: above kMaxRank it is an error, not a billion unknown dims.
constexpr int64_t kMaxRank = 64;
TensorType rankOnly(InferContext &c, DType dt, std::optional<int64_t> rank) {
  if (rank && (*rank < 0 || *rank > kMaxRank))
    c.error("the result would have rank " + str(*rank) + "; etac supports ranks up to " + str(kMaxRank));
  return rank ? TensorType(dt, unknownDims(*rank)) : TensorType::unranked(dt);
}

// Normalises a list of distinct axes of a rank-`rank` tensor.
std::vector<int64_t> normAxes(InferContext &c, const std::vector<int64_t> &axes, int64_t rank) {
  std::vector<int64_t> r;
  std::set<int64_t> seen;
  for (int64_t a : axes) {
    int64_t n = normAxis(c, a, rank);
    if (!seen.insert(n).second) c.error("axis " + str(a) + " is repeated");
    r.push_back(n);
  }
  return r;
}

// Constant indices into a dim of size n must lie in [-n, n).
void checkIndexRange(InferContext &c, size_t i, const Dim &n) {
  const Tensor *t = c.constant(i);
  if (!t || !n.isConstant()) return;
  for (int64_t v : t->toInts())
    if (v < -n.value() || v >= n.value())
      c.error("index " + str(v) + " is out of range for a dim of size " + n.str());
}

Dim product(const Dims &d, size_t first, size_t last) {
  Dim p = 1;
  for (size_t i = first; i < last; ++i) p = p * d[i];
  return p;
}

void requireOneOf(InferContext &c, const std::string &attr, const std::string &value,
                  std::initializer_list<const char *> allowed) {
  std::string list;
  for (const char *a : allowed) {
    if (value == a) return;
    list += std::string(list.empty() ? "" : ", ") + a;
  }
  c.error(attr + " '" + value + "' is not one of " + list);
}

// k if a == k * b for an integer k, b symbolic; else nullopt.
std::optional<int64_t> multipleOf(const Dim &a, const Dim &b) {
  if (a.isUnknown() || b.isUnknown() || b.terms().empty()) return std::nullopt;
  const auto &[sym, cb] = *b.terms().begin();
  auto it = a.terms().find(sym);
  if (it == a.terms().end() || it->second % cb != 0) return std::nullopt;
  int64_t k = it->second / cb;
  if (a != b * Dim(k)) return std::nullopt;
  return k;
}

// prod(num) / prod(den) as an affine dim, cancelling symbolic factors that
// are equal or proportional (2*n against n); unknown when that is not affine
// or not exact.
Dim quotient(const Dims &num, const Dims &den) {
  int64_t k = 1;
  Dims rest;  // prod(num) = k * prod(rest)
  for (const Dim &d : num) {
    if (!d.isConstant())
      rest.push_back(d);
    else if (__builtin_mul_overflow(k, d.value(), &k))
      return Dim::unknown();
  }
  int64_t q = 1;  // prod(den) = q * prod(the symbolic dims of den)
  for (const Dim &d : den) {
    if (d.isConstant()) {
      if (__builtin_mul_overflow(q, d.value(), &q)) return Dim::unknown();
      continue;
    }
    size_t i = 0;
    for (; i < rest.size(); ++i) {
      if (auto m = multipleOf(rest[i], d)) {  // r = m*d: r/d = m
        if (__builtin_mul_overflow(k, *m, &k)) return Dim::unknown();
        break;
      }
      if (auto m = multipleOf(d, rest[i])) {  // d = m*r: r/d = 1/m
        if (__builtin_mul_overflow(q, *m, &q)) return Dim::unknown();
        break;
      }
    }
    if (i == rest.size()) return Dim::unknown();
    rest.erase(rest.begin() + i);
  }
  if (rest.size() > 1) return Dim::unknown();
  Dim p = rest.empty() ? Dim(k) : rest[0] * Dim(k);
  return p.divExact(q);
}

// Reshape's result dims for a known shape: 0 copies an input dim (unless
// allowzero), one -1 takes what is left. A symbolic entry (a shape value such
// as text_len+96) is the dim, taken to be positive; an unknown entry may be
// anything, 0 and -1 included, so it leaves its own dim unknown (and the -1
// dim, whose quotient then involves an unknown).
Dims reshapeDims(InferContext &c, const TensorType &in, const Dims &shape) {
  bool allowZero = c.op.getInt("allowzero", 0) != 0;
  Dims dims;
  std::optional<size_t> inferred;
  bool hasZero = false;
  for (size_t i = 0; i < shape.size(); ++i) {
    if (!shape[i].isConstant()) {
      dims.push_back(shape[i]);
      continue;
    }
    int64_t s = shape[i].value();
    if (s == -1) {
      if (inferred) c.error("shape has more than one -1");
      inferred = i;
      dims.push_back(Dim::unknown());
    } else if (s == 0 && !allowZero) {  // 0 copies the input dim
      if (in.ranked && i >= in.rank())
        c.error("shape[" + std::to_string(i) + "] = 0 copies a dim the input " + in.str() + " lacks");
      dims.push_back(in.ranked ? in.dims[i] : Dim::unknown());
    } else if (s < 0) {
      c.error("invalid shape value " + std::to_string(s));
    } else {
      hasZero |= s == 0;
      dims.push_back(s);
    }
  }
  if (inferred && hasZero) c.error("shape has both 0 and -1 while allowzero=1");
  if (!in.ranked) return dims;

  Dims known = dims;
  if (inferred) known.erase(known.begin() + *inferred);
  TensorType others(in.dtype, known);
  if (in.isStatic() && others.isStatic()) {
    int64_t total = *in.numElements(), part = *others.numElements();
    bool fits = inferred ? part != 0 && total % part == 0 : total == part;
    if (!fits) c.error("cannot reshape " + in.str() + " to " + TensorType(in.dtype, dims).str());
  }
  if (inferred) dims[*inferred] = quotient(in.dims, known);
  return dims;
}

// ---- type functions ----

void inferConstant(InferContext &c) {
  const Tensor &t = c.op.getTensor("value");
  result(c, t.type());
  if (auto v = shapeValueOf(t)) c.setResultValue(0, *v);
}

void inferReshape(InferContext &c) {
  const TensorType &x = c.in(0);
  auto len = listLength(c, 1, "shape");
  auto shape = c.shapeValue(1);
  result(c, shape ? TensorType(x.dtype, reshapeDims(c, x, *shape)) : rankOnly(c, x.dtype, len));
  passShapeValue(c, 0);
}

void inferTranspose(InferContext &c) {
  const TensorType &x = c.in(0);
  if (!x.ranked && !c.op.hasAttr("perm")) return result(c, x);
  size_t r = x.ranked ? x.rank() : c.op.getInts("perm").size();
  std::vector<int64_t> reversed(r);
  std::iota(reversed.rbegin(), reversed.rend(), 0);
  std::vector<int64_t> perm = c.op.getInts("perm", reversed);
  if (perm.size() != r) c.error("perm has " + str(perm.size()) + " entries for rank " + str(r));
  std::vector<bool> seen(r);
  for (int64_t p : perm) {
    if (p < 0 || p >= static_cast<int64_t>(r) || seen[p])
      c.error("perm is not a permutation of 0.." + str(r - 1));
    seen[p] = true;
  }
  if (!x.ranked) return result(c, TensorType(x.dtype, unknownDims(r)));
  Dims dims;
  for (int64_t p : perm) dims.push_back(x.dims[p]);
  result(c, TensorType(x.dtype, dims));
}

void inferConcat(InferContext &c) {
  requireSameDType(c);
  const TensorType *ref = nullptr;
  for (size_t i = 0; i < c.numInputs() && !ref; ++i)
    if (c.in(i).ranked) ref = &c.in(i);
  if (!ref) return result(c, TensorType::unranked(c.in(0).dtype));
  int64_t r = ref->rank();
  int64_t axis = normAxis(c, c.op.getInt("axis"), r);
  Dims dims = ref->dims;
  dims[axis] = 0;
  for (size_t i = 0; i < c.numInputs(); ++i) {
    const TensorType &t = c.in(i);
    if (!t.ranked) {
      dims[axis] = Dim::unknown();
      continue;
    }
    if (static_cast<int64_t>(t.rank()) != r)
      c.error("operands have different ranks: " + ref->str() + " and " + t.str());
    for (int64_t k = 0; k < r; ++k)
      if (k != axis) dims[k] = mergeDims(dims[k], t.dims[k], c, "dim " + str(k));
    dims[axis] = dims[axis] + t.dims[axis];
  }
  result(c, TensorType(ref->dtype, dims));
  if (!carriesShapeValue(c.results[0])) return;
  ShapeValue v;  // 1-D operands (along axis 0): their elements one after the other
  for (size_t i = 0; i < c.numInputs(); ++i) {
    auto part = shapeValueOrUnknown(c, i);
    if (!part) return;
    v.insert(v.end(), part->begin(), part->end());
  }
  c.setResultValue(0, v);
}

// The elements of a 1-D shape value that a Slice with constant bounds keeps.
void sliceShapeValue(InferContext &c) {
  if (!carriesShapeValue(c.results[0])) return;
  auto v = c.shapeValue(0);
  auto starts = constInts(c, 1), ends = constInts(c, 2);
  if (!v || c.in(0).rank() != 1 || !starts || !ends || starts->size() != 1 || ends->size() != 1) return;
  if (c.has(3) && constInts(c, 3) != std::vector<int64_t>{0} && constInts(c, 3) != std::vector<int64_t>{-1})
    return;
  int64_t step = 1;
  if (c.has(4)) {
    auto steps = constInts(c, 4);
    if (!steps || steps->size() != 1) return;
    step = (*steps)[0];
  }
  auto [first, count] = sliceBounds(static_cast<int64_t>(v->size()), (*starts)[0], (*ends)[0], step);
  ShapeValue r;
  for (int64_t k = 0; k < count.value(); ++k) r.push_back((*v)[first.value() + k * step]);
  c.setResultValue(0, r);
}

void inferSlice(InferContext &c) {
  const TensorType &x = c.in(0);
  const char *names[] = {"data", "starts", "ends", "axes", "steps"};
  for (size_t i = 1; i < 5; ++i) listLength(c, i, names[i]);
  if (!x.ranked) return result(c, x);
  int64_t r = x.rank();
  auto starts = c.shapeValue(1), ends = c.shapeValue(2);
  std::optional<std::vector<int64_t>> axes;
  if (c.has(3)) {
    axes = constInts(c, 3);
  } else if (auto n = starts ? std::optional<int64_t>(starts->size()) : listLength(c, 1, "starts")) {
    axes.emplace(*n);
    std::iota(axes->begin(), axes->end(), 0);
  }
  if (!axes) return result(c, TensorType(x.dtype, unknownDims(r)));  // any dim may be sliced
  std::vector<int64_t> ax = normAxes(c, *axes, r);
  auto steps = c.has(4) ? constInts(c, 4) : std::optional(std::vector<int64_t>(ax.size(), 1));
  Dims dims = x.dims;
  if (!starts || !ends || !steps) {
    for (int64_t a : ax) dims[a] = Dim::unknown();
    return result(c, TensorType(x.dtype, dims));
  }
  if (starts->size() != ax.size() || ends->size() != ax.size() || steps->size() != ax.size())
    c.error("starts, ends, axes and steps must have the same length");
  for (size_t i = 0; i < ax.size(); ++i) {
    int64_t step = (*steps)[i];
    if (step == 0 || step == INT64_MIN) c.error("invalid step " + str(step));
    dims[ax[i]] = sliceBoundsSymbolic(x.dims[ax[i]], (*starts)[i], (*ends)[i], step).second;
  }
  result(c, TensorType(x.dtype, dims));
  sliceShapeValue(c);
}

void inferSplit(InferContext &c) {
  const TensorType &x = c.in(0);
  size_t n = c.op.outputs.size();
  if (!x.ranked) {
    c.results.assign(n, x);
    return;
  }
  int64_t axis = normAxis(c, c.op.getInt("axis", 0), x.rank());
  const Dim &d = x.dims[axis];
  Dims sizes(n, Dim::unknown());
  if (c.has(1)) {
    listLength(c, 1, "split");
    if (auto split = c.shapeValue(1)) {
      if (split->size() != n)
        c.error("split has " + str(split->size()) + " sizes for " + str(n) + " results");
      Dim sum = 0;
      std::optional<size_t> unknownAt;  // the one unknown size, if only one
      size_t unknowns = 0;
      for (size_t i = 0; i < n; ++i) {
        const Dim &s = (*split)[i];
        if (s.isConstant() && s.value() < 0) c.error("negative split size " + s.str());
        sizes[i] = s;
        if (s.isUnknown()) {
          ++unknowns;
          unknownAt = i;
        } else {
          sum = sum + s;
        }
      }
      if (unknowns == 0 && d.isConstant() && sum.isConstant() && sum.value() != d.value())
        c.error("split sizes add up to " + sum.str() + ", but the dim is " + d.str());
      if (unknowns == 1) {  // the sizes add up to the dim
        sizes[*unknownAt] = d - sum;
        if (sizes[*unknownAt].isConstant() && sizes[*unknownAt].value() < 0)
          c.error("split sizes add up to more than the dim " + d.str());
      }
    }
  } else {
    if (d.isConstant() && d.value() % static_cast<int64_t>(n) != 0)
      c.error("dim " + d.str() + " does not split into " + str(n) + " equal parts");
    sizes.assign(n, d.divExact(n));
  }
  for (const Dim &s : sizes) {
    Dims dims = x.dims;
    dims[axis] = s;
    result(c, TensorType(x.dtype, dims));
  }
}

void inferGather(InferContext &c) {
  const TensorType &x = c.in(0), &idx = c.in(1);
  requireIndices(c, 1, "indices");
  if (!x.ranked || !idx.ranked) return result(c, TensorType::unranked(x.dtype));
  if (x.rank() == 0) c.error("cannot gather from a scalar");
  int64_t axis = normAxis(c, c.op.getInt("axis", 0), x.rank());
  checkIndexRange(c, 1, x.dims[axis]);
  Dims dims(x.dims.begin(), x.dims.begin() + axis);
  dims.insert(dims.end(), idx.dims.begin(), idx.dims.end());
  dims.insert(dims.end(), x.dims.begin() + axis + 1, x.dims.end());
  result(c, TensorType(x.dtype, dims));
  // Elements of a 1-D shape value at constant indices.
  if (!carriesShapeValue(c.results[0])) return;
  auto v = c.shapeValue(0);
  auto indices = constInts(c, 1);
  if (!v || !indices || x.rank() != 1) return;
  ShapeValue picked;
  int64_t n = static_cast<int64_t>(v->size());
  for (int64_t i : *indices) {
    if (i < -n || i >= n) return;
    picked.push_back((*v)[i < 0 ? i + n : i]);
  }
  c.setResultValue(0, picked);
}

void inferGatherElements(InferContext &c) {
  const TensorType &x = c.in(0), &idx = c.in(1);
  requireIndices(c, 1, "indices");
  if (!idx.ranked) return result(c, x.ranked ? TensorType(x.dtype, unknownDims(x.rank())) : x);
  if (x.ranked) {
    if (x.rank() != idx.rank() || x.rank() == 0)
      c.error("data " + x.str() + " and indices " + idx.str() + " must have the same non-zero rank");
    checkIndexRange(c, 1, x.dims[normAxis(c, c.op.getInt("axis", 0), x.rank())]);
  }
  result(c, TensorType(x.dtype, idx.dims));
}

void inferGatherND(InferContext &c) {
  const TensorType &x = c.in(0), &idx = c.in(1);
  if (idx.dtype != DType::I64) c.error("indices must be i64, got " + idx.str());
  if (!x.ranked || !idx.ranked) return result(c, TensorType::unranked(x.dtype));
  int64_t r = x.rank(), q = idx.rank(), b = c.op.getInt("batch_dims", 0);
  if (r < 1 || q < 1) c.error("data and indices must not be scalars");
  if (b < 0 || b >= std::min(r, q)) c.error("batch_dims " + str(b) + " is out of range");
  const Dim &last = idx.dims[q - 1];
  if (!last.isConstant()) return result(c, TensorType::unranked(x.dtype));
  int64_t k = last.value();
  if (k < 1 || k > r - b) c.error("index tuples of length " + str(k) + " do not fit data " + x.str());
  Dims dims(idx.dims.begin(), idx.dims.end() - 1);
  for (int64_t i = 0; i < b; ++i) dims[i] = mergeDims(dims[i], x.dims[i], c, "batch dim " + str(i));
  dims.insert(dims.end(), x.dims.begin() + b + k, x.dims.end());
  result(c, TensorType(x.dtype, dims));
}

void unsqueezeType(InferContext &c) {
  const TensorType &x = c.in(0);
  auto len = listLength(c, 1, "axes");
  auto axes = constInts(c, 1);
  if (!x.ranked) return result(c, x);
  if (!axes)
    return result(c, rankOnly(c, x.dtype, len ? std::optional<int64_t>(x.rank() + *len) : std::nullopt));
  int64_t r = x.rank() + axes->size();
  std::vector<bool> isNew(r);
  for (int64_t a : normAxes(c, *axes, r)) isNew[a] = true;
  Dims dims;
  for (int64_t i = 0, next = 0; i < r; ++i) dims.push_back(isNew[i] ? Dim(1) : x.dims[next++]);
  result(c, TensorType(x.dtype, dims));
}

void squeezeType(InferContext &c) {
  const TensorType &x = c.in(0);
  if (!x.ranked) return result(c, x);
  Dims dims;
  if (!c.has(1)) {  // drop every dim of size 1: needs to know which are
    for (const Dim &d : x.dims) {
      if (!d.isConstant()) return result(c, TensorType::unranked(x.dtype));
      if (d.value() != 1) dims.push_back(d);
    }
    return result(c, TensorType(x.dtype, dims));
  }
  auto len = listLength(c, 1, "axes");
  auto axes = constInts(c, 1);
  int64_t r = x.rank();
  if (!axes) {
    if (len && *len > r) c.error("cannot squeeze " + str(*len) + " axes of " + x.str());
    return result(c, rankOnly(c, x.dtype, len ? std::optional<int64_t>(r - *len) : std::nullopt));
  }
  std::vector<bool> drop(r);
  for (int64_t a : normAxes(c, *axes, r)) {
    if (x.dims[a].isConstant() && x.dims[a].value() != 1)
      c.error("cannot squeeze dim " + str(a) + " of " + x.str() + ": its size is not 1");
    drop[a] = true;
  }
  for (int64_t i = 0; i < r; ++i)
    if (!drop[i]) dims.push_back(x.dims[i]);
  result(c, TensorType(x.dtype, dims));
}

void inferUnsqueeze(InferContext &c) {
  unsqueezeType(c);
  passShapeValue(c, 0);
}

void inferSqueeze(InferContext &c) {
  squeezeType(c);
  passShapeValue(c, 0);
}

// A shape operand's entries as dims: constants must not be negative.
Dims shapeDims(InferContext &c, const ShapeValue &shape) {
  for (const Dim &d : shape)
    if (d.isConstant() && d.value() < 0) c.error("invalid shape value " + d.str());
  return shape;
}

// The shape value of a result that repeats a scalar or broadcasts a 1-D
// value (Expand, ConstantOfShape).
void broadcastShapeValue(InferContext &c, const ShapeValue &v) {
  if (c.results.empty() || !carriesShapeValue(c.results[0])) return;
  size_t n = *c.results[0].numElements();
  if (v.size() == n) return c.setResultValue(0, v);
  if (v.size() == 1) c.setResultValue(0, ShapeValue(n, v[0]));
}

void inferExpand(InferContext &c) {
  const TensorType &x = c.in(0);
  auto len = listLength(c, 1, "shape");
  if (!x.ranked) return result(c, TensorType::unranked(x.dtype));
  if (auto shape = c.shapeValue(1)) {
    result(c, TensorType(x.dtype, broadcastShapes(x.dims, shapeDims(c, *shape), c)));
    if (!carriesShapeValue(c.results[0])) return;
    if (auto v = c.shapeValue(0)) broadcastShapeValue(c, *v);
    return;
  }
  if (!len) return result(c, TensorType::unranked(x.dtype));
  // Only a dim that cannot be broadcast (a constant other than 1) is known.
  size_t n = std::max<size_t>(x.rank(), *len);
  Dims dims = unknownDims(n);
  for (size_t i = 0; i < x.rank(); ++i) {
    const Dim &d = x.dims[i];
    if (d.isConstant() && d.value() != 1) dims[n - x.rank() + i] = d;
  }
  result(c, TensorType(x.dtype, dims));
}

void inferShape(InferContext &c) {
  const TensorType &x = c.in(0);
  if (!x.ranked) return result(c, TensorType(DType::I64, {Dim::unknown()}));
  auto [start, end] = shapeOpRange(c.op, x.rank());
  result(c, TensorType(DType::I64, {end - start}));
  c.setResultValue(0, Dims(x.dims.begin() + start, x.dims.begin() + end));
}

void inferSize(InferContext &c) {
  result(c, TensorType(DType::I64, {}));
  const TensorType &x = c.in(0);
  if (x.ranked) c.setResultValue(0, {product(x.dims, 0, x.rank())});
}

void inferConstantOfShape(InferContext &c) {
  auto len = listLength(c, 0, "shape");
  DType dt = DType::F32;
  if (c.op.hasAttr("value")) {
    const Tensor &v = c.op.getTensor("value");
    if (v.numel() != 1) c.error("value must hold one element, got " + v.type().str());
    dt = v.dtype();
  }
  auto shape = c.shapeValue(0);
  if (!shape) return result(c, rankOnly(c, dt, len));
  result(c, TensorType(dt, shapeDims(c, *shape)));
  if (!c.op.hasAttr("value")) return;  // f32 zeros
  if (auto v = shapeValueOf(c.op.getTensor("value"))) broadcastShapeValue(c, *v);
}

// Element count of an integer Range whose start and limit are shape values:
// max(ceil((limit - start) / delta), 0) for a constant delta: L+96 for
// Range(0, L+96, 1). A symbolic span is taken to be non-negative (as for
// slices) unless provably not; unknown when the count is not affine.
//
// A float Range counts the same way when its start and limit are integral:
// torch exports `torch.arange(L, dtype=torch.float)` as Range(0.0, Cast(L),
// 1.0), so a float operand is known as a constant with an integral value or
// as the Cast to float of an integer shape value. A float delta counts when
// it or its inverse is integral (a Range by 0.5 has twice the span's elements).
std::optional<Dim> rangeOperand(InferContext &c, size_t i) {
  if (!isFloat(c.in(i).dtype)) {
    auto v = c.shapeValue(i);
    if (v && v->size() == 1) return (*v)[0];
    return std::nullopt;
  }
  if (const Tensor *t = c.constant(i)) {
    if (t->numel() != 1) return std::nullopt;
    double x = t->getDouble(0);
    if (std::isfinite(x) && std::fabs(x) < 1e15 && x == std::floor(x)) return Dim(static_cast<int64_t>(x));
    return std::nullopt;
  }
  const Value *v = c.op.input(i);
  const Op *cast = v ? v->producer : nullptr;
  if (!cast || cast->kind != "Cast" || !cast->input(0) || isFloat(cast->input(0)->type.dtype))
    return std::nullopt;
  // The Cast's operand is not an operand of the Range: its shape value is
  // read as recorded on it (import and inferGraphTypes record them in order).
  const auto &sv = cast->input(0)->shapeValue;
  if (!sv || sv->size() != 1) return std::nullopt;
  // An f32 holds integers exactly up to 2^24: a shape entry beyond is not exact.
  const Dim &d = (*sv)[0];
  if (d.isConstant() && std::llabs(d.value()) > (int64_t(1) << 24)) return std::nullopt;
  return d;
}

Dim rangeLengthSymbolic(InferContext &c) {
  auto s = rangeOperand(c, 0), l = rangeOperand(c, 1);
  if (!s || !l) return Dim::unknown();
  int64_t delta = 0;
  if (const Tensor *t = c.constant(2); t && isFloat(t->dtype())) {
    // A fractional step 1/k: k elements per unit of span.
    double x = t->numel() == 1 ? t->getDouble(0) : 0, inv = x != 0 ? 1.0 / x : 0;
    if (x != 0 && inv == std::floor(inv) && std::fabs(inv) < 1e6 && std::fabs(x) < 1) {
      Dim span = *l - *s;
      int64_t k = static_cast<int64_t>(inv);
      if (k < 0) span = Dim(0) - span, k = -k;
      if (span.isConstant()) return std::max<int64_t>(0, span.value() * k);
      if (provablyLE(span, 0)) return 0;
      return span * Dim(k);
    }
  }
  auto d = rangeOperand(c, 2);
  if (!d || !d->isConstant()) return Dim::unknown();
  delta = d->value();
  if (delta == 0) c.error("delta must not be zero");
  if (delta == INT64_MIN) return Dim::unknown();
  Dim span = *l - *s;
  if (span.isConstant()) {
    int64_t v = span.value(), n = v / delta;
    if (v % delta != 0 && (v < 0) == (delta < 0)) ++n;
    return std::max<int64_t>(0, n);
  }
  if (delta < 0) span = Dim(0) - span;
  if (provablyLE(span, 0)) return 0;  // empty, however long
  return span.divExact(std::abs(delta));
}

void inferRange(InferContext &c) {
  requireSameDType(c);
  DType dt = c.in(0).dtype;
  if (dt != DType::F32 && dt != DType::F64 && dt != DType::I16 && dt != DType::I32 && dt != DType::I64)
    c.error(std::string("element type ") + dtypeName(dt) + " is not supported");
  const char *names[] = {"start", "limit", "delta"};
  for (size_t i = 0; i < 3; ++i) requireSingleElement(c, i, names[i]);
  const Tensor *s = c.constant(0), *l = c.constant(1), *d = c.constant(2);
  if (s && l && d) {
    if (d->getDouble(0) == 0) c.error("delta must not be zero");
    result(c, TensorType(dt, {rangeLength(*s, *l, *d)}));
  } else {
    result(c, TensorType(dt, {rangeLengthSymbolic(c)}));
  }
  // A short integer range is itself a shape value.
  auto start = c.shapeValue(0), delta = c.shapeValue(2);
  const Dim &n = c.results[0].dims[0];
  if (!start || !delta || !n.isConstant() || n.value() > kMaxShapeValueElements) return;
  ShapeValue v;
  for (int64_t i = 0; i < n.value(); ++i) v.push_back((*start)[0] + (*delta)[0] * Dim(i));
  c.setResultValue(0, v);
}

void inferFlatten(InferContext &c) {
  const TensorType &x = c.in(0);
  if (!x.ranked) return result(c, TensorType(x.dtype, unknownDims(2)));
  int64_t r = x.rank(), axis = c.op.getInt("axis", 1);
  if (axis < -r || axis > r) c.error("axis " + str(axis) + " is out of range for rank " + str(r));
  if (axis < 0) axis += r;
  result(c, TensorType(x.dtype, {product(x.dims, 0, axis), product(x.dims, axis, r)}));
}

void inferTile(InferContext &c) {
  const TensorType &x = c.in(0);
  auto len = listLength(c, 1, "repeats");
  if (!x.ranked) return result(c, rankOnly(c, x.dtype, len));
  if (len && *len != static_cast<int64_t>(x.rank()))
    c.error("repeats has " + str(*len) + " entries for " + x.str());
  auto reps = c.shapeValue(1);
  if (!reps) return result(c, TensorType(x.dtype, unknownDims(x.rank())));
  Dims dims;
  for (size_t i = 0; i < x.rank(); ++i) {
    const Dim &k = (*reps)[i];
    if (k.isConstant() && k.value() < 0) c.error("negative repeat " + k.str());
    dims.push_back(x.dims[i] * k);
  }
  result(c, TensorType(x.dtype, dims));
}

void inferTrilu(InferContext &c) {
  const TensorType &x = c.in(0);
  if (x.ranked && x.rank() < 2) c.error("input must have rank >= 2, got " + x.str());
  requireIndices(c, 1, "k");
  requireSingleElement(c, 1, "k");
  result(c, x);
}

void inferPad(InferContext &c) {
  const TensorType &x = c.in(0);
  requireOneOf(c, "mode", c.op.getString("mode", "constant"), {"constant", "reflect", "edge"});
  auto len = listLength(c, 1, "pads");
  if (c.has(2)) {
    if (c.in(2).dtype != x.dtype) c.error("constant_value must have the element type of the data");
    requireSingleElement(c, 2, "constant_value");
  }
  if (!x.ranked) return result(c, x);
  int64_t r = x.rank();
  if (len && *len != 2 * r) c.error("pads has " + str(*len) + " entries for " + x.str());
  auto pads = c.shapeValue(1);
  if (!pads) return result(c, TensorType(x.dtype, unknownDims(r)));
  Dims dims;
  for (int64_t i = 0; i < r; ++i) {
    Dim d = x.dims[i] + (*pads)[i] + (*pads)[i + r];
    if (d.isConstant() && d.value() < 0) c.error("pads make dim " + str(i) + " negative");
    dims.push_back(d);
  }
  result(c, TensorType(x.dtype, dims));
}

void inferTopK(InferContext &c) {
  const TensorType &x = c.in(0);
  requireIndices(c, 1, "K");
  requireSingleElement(c, 1, "K");
  if (!x.ranked) {
    result(c, x);
    return result(c, TensorType::unranked(DType::I64));
  }
  int64_t axis = normAxis(c, c.op.getInt("axis", -1), x.rank());
  Dims dims = x.dims;
  dims[axis] = Dim::unknown();
  if (auto k = c.shapeValue(1)) {
    const Dim &kv = (*k)[0], &d = x.dims[axis];
    if (kv.isConstant() && (kv.value() < 0 || (d.isConstant() && kv.value() > d.value())))
      c.error("K = " + kv.str() + " is out of range for a dim of size " + d.str());
    dims[axis] = kv;
  }
  result(c, TensorType(x.dtype, dims));
  result(c, TensorType(DType::I64, dims));
}

void inferEyeLike(InferContext &c) {
  const TensorType &x = c.in(0);
  if (x.ranked && x.rank() != 2) c.error("input must be 2-D, got " + x.str());
  result(c, withDType(x, c.op.hasAttr("dtype") ? c.op.getType("dtype") : x.dtype));
}

void inferOneHot(InferContext &c) {
  const TensorType &idx = c.in(0), &values = c.in(2);
  requireSingleElement(c, 1, "depth");
  if (values.ranked && (values.rank() != 1 || (values.dims[0].isConstant() && values.dims[0].value() != 2)))
    c.error("values must hold [off_value, on_value], got " + values.str());
  if (!idx.ranked) return result(c, TensorType::unranked(values.dtype));
  int64_t axis = normAxis(c, c.op.getInt("axis", -1), idx.rank() + 1);
  Dim depth = Dim::unknown();
  if (const Tensor *d = c.constant(1)) {
    if (d->getInt(0) < 1) c.error("depth must be positive, got " + str(d->getInt(0)));
    depth = d->getInt(0);
  }
  Dims dims = idx.dims;
  dims.insert(dims.begin() + axis, depth);
  result(c, TensorType(values.dtype, dims));
}

void requireReduction(InferContext &c) {
  requireOneOf(c, "reduction", c.op.getString("reduction", "none"), {"none", "add", "mul", "max", "min"});
}

void inferScatterND(InferContext &c) {
  const TensorType &x = c.in(0), &idx = c.in(1), &upd = c.in(2);
  requireReduction(c);
  if (idx.dtype != DType::I64) c.error("indices must be i64, got " + idx.str());
  if (upd.dtype != x.dtype) c.error("updates must have the element type of the data");
  if (x.ranked && idx.ranked && upd.ranked && idx.rank() > 0 && idx.dims.back().isConstant()) {
    int64_t r = x.rank(), q = idx.rank(), k = idx.dims.back().value();
    if (k > r || static_cast<int64_t>(upd.rank()) != q - 1 + r - k)
      c.error("updates " + upd.str() + " do not match data " + x.str() + " and indices " + idx.str());
  }
  result(c, x);
}

void inferScatterElements(InferContext &c) {
  const TensorType &x = c.in(0), &idx = c.in(1), &upd = c.in(2);
  requireReduction(c);
  requireIndices(c, 1, "indices");
  if (upd.dtype != x.dtype) c.error("updates must have the element type of the data");
  if (x.ranked) {
    normAxis(c, c.op.getInt("axis", 0), x.rank());
    for (const TensorType *t : {&idx, &upd})
      if (t->ranked && t->rank() != x.rank()) c.error("data, indices and updates must have the same rank");
  }
  result(c, x);
}

void inferNonZero(InferContext &c) {
  const TensorType &x = c.in(0);
  result(c, TensorType(DType::I64, {x.ranked ? Dim(x.rank()) : Dim::unknown(), Dim::unknown()}));
}

// DepthToSpace / SpaceToDepth: [N,C,H,W] with C divided or multiplied by b*b.
void inferDepthSpace(InferContext &c, bool toSpace) {
  const TensorType &x = c.in(0);
  int64_t b = c.op.getInt("blocksize");
  if (b < 1) c.error("blocksize must be positive, got " + str(b));
  if (toSpace) requireOneOf(c, "mode", c.op.getString("mode", "DCR"), {"DCR", "CRD"});
  if (!x.ranked) return result(c, TensorType(x.dtype, unknownDims(4)));
  if (x.rank() != 4) c.error("input must be 4-D, got " + x.str());
  auto divide = [&](const Dim &d, int64_t by, const char *what) {
    if (d.isConstant() && d.value() % by != 0)
      c.error(std::string(what) + " " + d.str() + " is not a multiple of " + str(by));
    return d.divExact(by);
  };
  const Dims &d = x.dims;
  if (toSpace)
    return result(c,
                  TensorType(x.dtype, {d[0], divide(d[1], b * b, "channels"), d[2] * Dim(b), d[3] * Dim(b)}));
  result(c,
         TensorType(x.dtype, {d[0], d[1] * Dim(b * b), divide(d[2], b, "height"), divide(d[3], b, "width")}));
}

AttrSpec intAttr(const char *n) {
  return {n, AttrKind::Int};
}
AttrSpec intsAttr(const char *n) {
  return {n, AttrKind::Ints};
}
AttrSpec stringAttr(const char *n) {
  return {n, AttrKind::String};
}

}  // namespace

void registerTensorOps(OpRegistry &r) {
  std::vector<std::string> before = r.names();
  r.add({"Constant",
         0,
         0,
         1,
         1,
         {{"value", AttrKind::Tensor, true}},
         inferConstant,
         "a compile-time constant tensor"});
  r.add({"Reshape",
         2,
         2,
         1,
         1,
         {intAttr("allowzero")},
         inferReshape,
         "same elements in a new shape (0 copies a dim, -1 infers one)"});
  r.add({"Transpose", 1, 1, 1, 1, {intsAttr("perm")}, inferTranspose, "permutes the dims"});
  r.add({"Concat", 1, -1, 1, 1, {{"axis", AttrKind::Int, true}}, inferConcat, "joins tensors along an axis"});
  r.add({"Slice", 3, 5, 1, 1, {}, inferSlice, "strided sub-tensor by starts/ends/axes/steps"});
  r.add({"Split",
         1,
         2,
         1,
         -1,
         {intAttr("axis")},
         inferSplit,
         "splits along an axis, into given sizes or equal parts"});
  r.add({"Gather", 2, 2, 1, 1, {intAttr("axis")}, inferGather, "selects slices along an axis by index"});
  r.add({"GatherElements",
         2,
         2,
         1,
         1,
         {intAttr("axis")},
         inferGatherElements,
         "selects elements along an axis by per-element index"});
  r.add({"GatherND", 2, 2, 1, 1, {intAttr("batch_dims")}, inferGatherND, "selects slices by index tuples"});
  r.add({"Unsqueeze", 2, 2, 1, 1, {}, inferUnsqueeze, "inserts dims of size 1"});
  r.add({"Squeeze", 1, 2, 1, 1, {}, inferSqueeze, "removes dims of size 1"});
  r.add({"Expand", 2, 2, 1, 1, {}, inferExpand, "broadcasts to a shape"});
  r.add({"Shape",
         1,
         1,
         1,
         1,
         {intAttr("start"), intAttr("end")},
         inferShape,
         "the dims of a tensor (or a range of them) as i64"});
  r.add({"Size", 1, 1, 1, 1, {}, inferSize, "the element count as an i64 scalar"});
  r.add({"ConstantOfShape",
         1,
         1,
         1,
         1,
         {{"value", AttrKind::Tensor}},
         inferConstantOfShape,
         "a tensor of the given shape filled with one value"});
  r.add({"Range", 3, 3, 1, 1, {}, inferRange, "start, start+delta, ... up to limit"});
  r.add({"Flatten", 1, 1, 1, 1, {intAttr("axis")}, inferFlatten, "reshapes to 2-D around an axis"});
  r.add({"Tile", 2, 2, 1, 1, {}, inferTile, "repeats the tensor along each dim"});
  r.add({"Trilu",
         1,
         2,
         1,
         1,
         {intAttr("upper")},
         inferTrilu,
         "keeps the upper or lower triangle of the last two dims"});
  r.add({"Pad", 2, 3, 1, 1, {stringAttr("mode")}, inferPad, "pads with a constant, reflection or edge"});
  r.add({"TopK",
         2,
         2,
         2,
         2,
         {intAttr("axis"), intAttr("largest"), intAttr("sorted")},
         inferTopK,
         "the K largest or smallest elements along an axis and their indices"});
  r.add({"EyeLike",
         1,
         1,
         1,
         1,
         {{"dtype", AttrKind::Type}, intAttr("k")},
         inferEyeLike,
         "a 2-D identity-like matrix with ones on diagonal k"});
  r.add({"OneHot", 3, 3, 1, 1, {intAttr("axis")}, inferOneHot, "one-hot encodes indices"});
  r.add(
      {"ScatterND", 3, 3, 1, 1, {stringAttr("reduction")}, inferScatterND, "writes slices at index tuples"});
  r.add({"ScatterElements",
         3,
         3,
         1,
         1,
         {intAttr("axis"), stringAttr("reduction")},
         inferScatterElements,
         "writes elements at per-element indices along an axis"});
  r.add({"NonZero", 1, 1, 1, 1, {}, inferNonZero, "coordinates of the non-zero elements"});
  r.add({"DepthToSpace",
         1,
         1,
         1,
         1,
         {{"blocksize", AttrKind::Int, true}, stringAttr("mode")},
         [](InferContext &c) { inferDepthSpace(c, true); },
         "moves channel blocks into space"});
  r.add({"SpaceToDepth",
         1,
         1,
         1,
         1,
         {{"blocksize", AttrKind::Int, true}},
         [](InferContext &c) { inferDepthSpace(c, false); },
         "moves spatial blocks into channels"});
  // Data movement and making: no arithmetic, but TopK and NonZero (their
  // comparisons have no count the cost model could defend).
  for (const std::string &k : ops::addedSince(r, before))
    if (k != "TopK" && k != "NonZero") r.describe(k, kNoArithmetic);
  for (const char *k : {"Reshape", "Flatten", "Squeeze", "Unsqueeze"}) r.describe(k, kView);
  for (const char *k : {"Shape", "Size"}) r.describe(k, kShapeOnly);
}

}  // namespace etac
