#include "Algebra.h"

#include <cmath>

#include "etac/ir/OpKinds.h"

namespace etac::algebra {

namespace {

bool isIntegral(double e) {
  return e == std::floor(e);
}

void multiply(ProductForm &into, const ProductForm &f, double power) {
  into.coef *= std::pow(f.coef, power);
  for (const auto &[base, e] : f.factors) {
    double &slot = into.factors[base];
    slot += e * power;
    if (slot == 0) into.factors.erase(base);
  }
  into.ops.insert(f.ops.begin(), f.ops.end());
}

ProductForm atom(Value *v) {
  ProductForm f;
  f.factors[v] = 1;
  return f;
}

// f^power, or nullopt where distributing the power would not be exact.
std::optional<ProductForm> power(const ProductForm &f, double p) {
  if (!isIntegral(p)) {
    if (!(f.coef > 0)) return std::nullopt;
    for (const auto &[base, e] : f.factors)
      if (e != 1) return std::nullopt;
  }
  if (f.coef == 0 && p < 0) return std::nullopt;
  ProductForm r;
  r.ops = f.ops;
  multiply(r, f, p);
  r.ops.insert(f.ops.begin(), f.ops.end());
  return r;
}

}  // namespace

double ProductForm::exponent(Value *base) const {
  auto it = factors.find(base);
  return it == factors.end() ? 0 : it->second;
}

std::map<Value *, double> ProductForm::without(std::initializer_list<Value *> bases) const {
  std::map<Value *, double> r = factors;
  for (Value *b : bases) r.erase(b);
  return r;
}

std::optional<double> scalarConstant(const Value *v) {
  if (!constantOf(v)) return std::nullopt;
  const Tensor &t = *constantOf(v);
  if (t.numel() == 0 || t.isPlaceholder() || !isFloat(t.dtype())) return std::nullopt;
  // Every dim 1: it broadcasts away against any operand of at least its rank
  // (the rewrite drivers check that the fused op keeps the root's type).
  if (t.numel() != 1) return std::nullopt;
  return t.getDouble(0);
}

bool near(double a, double b, double tol) {
  return std::fabs(a - b) <= tol * std::max(1.0, std::fabs(b));
}

std::optional<std::pair<Value *, double>> plusConstant(Value *v) {
  Op *o = v ? v->producer : nullptr;
  if (!o || o->kind != kind::Add || o->inputs.size() != 2) return std::nullopt;
  for (int side = 0; side < 2; ++side)
    if (auto c = scalarConstant(o->input(side)); c && !scalarConstant(o->input(1 - side)))
      return std::make_pair(o->input(1 - side), *c);
  return std::nullopt;
}

ProductForm productForm(Value *v, int depth) {
  Op *o = v->producer;
  if (auto c = scalarConstant(v)) {
    ProductForm f;
    f.coef = *c;
    return f;
  }
  if (!o || depth <= 0 || v->resultIndex != 0 || !isFloat(v->type.dtype)) return atom(v);
  auto read = [&](size_t i) { return productForm(o->input(i), depth - 1); };
  std::optional<ProductForm> r;
  const std::string &k = o->kind;
  if (k == "Mul" && o->inputs.size() == 2) {
    ProductForm f = read(0);
    multiply(f, read(1), 1);
    r = f;
  } else if (k == "Div" && o->inputs.size() == 2) {
    ProductForm f = read(0), d = read(1);
    if (d.coef != 0) {
      multiply(f, d, -1);
      r = f;
    }
  } else if (k == "Reciprocal") {
    r = power(read(0), -1);
  } else if (k == "Neg") {
    ProductForm f = read(0);
    f.coef = -f.coef;
    r = f;
  } else if (k == "Sqrt") {
    r = power(read(0), 0.5);
  } else if (k == "Pow" && o->inputs.size() == 2) {
    if (auto e = scalarConstant(o->input(1))) r = power(read(0), *e);
  } else if (k == "Cast" && o->input(0) && o->input(0)->type.dtype == v->type.dtype) {
    r = read(0);
  }
  if (!r) return atom(v);
  r->ops.insert(o);
  return *r;
}

}  // namespace etac::algebra
