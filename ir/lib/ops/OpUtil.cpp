#include "OpUtil.h"

#include <algorithm>

namespace etac::ops {

Dim broadcastDim(const Dim &a, const Dim &b, InferContext &c) {
  if (a == b) return a;
  if (a.isConstant() && a.value() == 1) return b;
  if (b.isConstant() && b.value() == 1) return a;
  if (a.isConstant() && b.isConstant()) c.error("cannot broadcast dims " + a.str() + " and " + b.str());
  // A constant other than 1 against a symbolic or unknown dim: that one must
  // be 1 or the constant at run time, and the result is the constant.
  if (a.isConstant()) return a;
  if (b.isConstant()) return b;
  // A symbolic dim against another: they must be equal at run time (or one
  // of them 1), which we cannot tell here.
  return Dim::unknown();
}

// Two dims that must be equal, as one (the more informative); rejects two
// different constants.
Dim mergeDims(const Dim &a, const Dim &b, InferContext &c, const std::string &what) {
  if (a.isUnknown()) return b;
  if (b.isUnknown() || a == b) return a;
  if (a.isConstant() && b.isConstant()) c.error(what + " mismatch: " + a.str() + " vs " + b.str());
  // They must agree at run time; the constant (or the first) says more.
  return b.isConstant() ? b : a;
}

// Numpy broadcast of two shapes.
std::vector<Dim> broadcastShapes(std::vector<Dim> a, std::vector<Dim> b, InferContext &c) {
  size_t n = std::max(a.size(), b.size());
  a.insert(a.begin(), n - a.size(), Dim(1));
  b.insert(b.begin(), n - b.size(), Dim(1));
  for (size_t i = 0; i < n; ++i) a[i] = broadcastDim(a[i], b[i], c);
  return a;
}

TensorType broadcastTypes(InferContext &c, size_t first, size_t last) {
  last = std::min(last, c.numInputs());
  std::optional<TensorType> result;
  for (size_t i = first; i < last; ++i) {
    if (!c.has(i)) continue;
    const TensorType &t = c.in(i);
    if (!result) {
      result = t;
      continue;
    }
    if (!result->ranked || !t.ranked) {
      *result = TensorType::unranked(result->dtype);
      continue;
    }
    result->dims = broadcastShapes(result->dims, t.dims, c);
  }
  if (!result) c.error("no operands to broadcast");
  return *result;
}

TensorType withDType(const TensorType &t, DType d) {
  TensorType r = t;
  r.dtype = d;
  return r;
}

int64_t normAxis(InferContext &c, int64_t axis, int64_t rank) {
  if (axis < -rank || axis >= rank)
    c.error("axis " + std::to_string(axis) + " is out of range for rank " + std::to_string(rank));
  return axis < 0 ? axis + rank : axis;
}

void requireSameDType(InferContext &c, size_t first, size_t last) {
  last = std::min(last, c.numInputs());
  std::optional<DType> dt;
  for (size_t i = first; i < last; ++i) {
    if (!c.has(i)) continue;
    if (!dt)
      dt = c.in(i).dtype;
    else if (*dt != c.in(i).dtype)
      c.error(std::string("operands must have the same element type, got ") + dtypeName(*dt) + " and " +
              dtypeName(c.in(i).dtype));
  }
}

std::optional<std::vector<int64_t>> constInts(InferContext &c, size_t i) {
  if (const Tensor *t = c.constant(i)) return t->toInts();
  std::optional<ShapeValue> v = c.shapeValue(i);
  if (!v) return std::nullopt;
  std::vector<int64_t> r;
  for (const Dim &d : *v) {
    if (!d.isConstant()) return std::nullopt;
    r.push_back(d.value());
  }
  return r;
}

std::optional<ShapeValue> shapeValueOrUnknown(InferContext &c, size_t i) {
  if (std::optional<ShapeValue> v = c.shapeValue(i)) return v;
  if (!c.has(i) || !carriesShapeValue(c.in(i))) return std::nullopt;
  return ShapeValue(*c.in(i).numElements(), Dim::unknown());
}

void passShapeValue(InferContext &c, size_t from, size_t to) {
  if (to >= c.results.size() || !carriesShapeValue(c.results[to])) return;
  std::optional<ShapeValue> v = c.shapeValue(from);
  if (!v) return;
  if (*c.results[to].numElements() == static_cast<int64_t>(v->size())) c.setResultValue(to, std::move(*v));
}

std::optional<int64_t> lowerBound(const Dim &d) {
  if (d.isUnknown()) return std::nullopt;
  int64_t lb = d.constantPart();
  for (const auto &[sym, coeff] : d.terms()) {
    if (coeff < 0) return std::nullopt;
    lb += coeff;
  }
  return lb;
}

bool provablyLE(const Dim &a, const Dim &b) {
  auto lb = lowerBound(b - a);
  return lb && *lb >= 0;
}

std::vector<std::string> addedSince(const OpRegistry &r, const std::vector<std::string> &before) {
  std::vector<std::string> added;
  for (const std::string &n : r.names())
    if (!std::binary_search(before.begin(), before.end(), n)) added.push_back(n);
  return added;
}

OpCost productCost(double m, double k, double n) {
  return {2 * m * k * n, m * k * n};
}

}  // namespace etac::ops
