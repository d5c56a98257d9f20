// Multiplicative normal form of an element-wise expression, so that the
// activation and norm fusions match the algebra of a subgraph rather than one
// way of writing it. A value v is read as
//
//   v = coef * prod_i base_i ^ exp_i
//
// through Mul, Div, Reciprocal, Neg, Sqrt, Pow by a constant, no-op Casts and
// scalar constants; any other producer is an atom (a base with exponent 1).
// x*x, Pow(x, 2) and x*x^1 all give {x: 2}; x/sqrt(s), x*Reciprocal(Sqrt(s))
// and x*Pow(s, -0.5) all give {x: 1, s: -0.5}. The rules are exact for real
// numbers: a fractional power is only distributed over a form whose factors
// it keeps real and single-valued (a positive coefficient and atoms with
// exponent 1, as in sqrt(c*s) = sqrt(c)*sqrt(s) for s >= 0); anything else,
// such as sqrt(x*x) = |x|, stays an atom.
#pragma once

#include <map>
#include <optional>
#include <set>

#include "etac/ir/Graph.h"

namespace etac::algebra {

struct ProductForm {
  double coef = 1;
  std::map<Value *, double> factors;  // base -> exponent, no zero exponents
  std::set<Op *> ops;                 // the ops read through (not the atoms' producers)

  // The exponent of `base` (0 if absent).
  double exponent(Value *base) const;
  // The bases other than those listed.
  std::map<Value *, double> without(std::initializer_list<Value *> bases) const;
};

// The normal form of v. Reads through at most `depth` ops.
ProductForm productForm(Value *v, int depth = 16);

// The value of a scalar constant (a Constant with one element, or all of whose
// elements are equal and whose shape broadcasts away), else nullopt.
std::optional<double> scalarConstant(const Value *v);

// Whether a and b agree to a relative tolerance.
bool near(double a, double b, double tol = 1e-6);

// v = Add(a, c) or Add(c, a) with c a scalar constant: (a, c).
std::optional<std::pair<Value *, double>> plusConstant(Value *v);

}  // namespace etac::algebra
