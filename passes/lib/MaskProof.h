// Proves that an attention mask is causal from the ops that compute it,
// for every sequence length, by abstract evaluation: a mask built from
// shapes and constants (Range, Positions, Trilu, ConstantOfShape, Expand,
// Unsqueeze, Where, Greater/Less, Cast, Add/Sub/Mul/Neg/Not, Slice, or a
// constant table) is evaluated as a function of the element's indices, never
// by running it at one size.
//
// The abstract values: an integer-affine function of the indices
// (c0 + sum_k a_k x_k, x_k the index of the k-th axis from the right, so
// k = 1 is the key j and k = 2 the query i), or a two-valued select
// "A(x) >= 0 ? tv : fv" of such a function A. A causal mask is the select on
// j - i - 1 >= 0 (key after query) with the future value a huge negative
// (additive) or false (a keep condition), and 0 (or true) elsewhere.
#pragma once

#include <map>
#include <optional>
#include <string>

#include "etac/ir/Graph.h"

namespace etac::mask {

struct Affine {
  std::map<int, double> coef;  // axis from the right (1 = last) -> coefficient
  double c0 = 0;
  bool integral = true;  // integer coefficients and constant, integer indices
  bool isConstant() const { return coef.empty(); }
};

struct Abstract {
  bool select = false;  // else affine
  Affine a;             // the value, or the select's condition a >= 0
  double tv = 0, fv = 0;
  bool boolean = false;
};

// The abstract value of v, or nullopt with the reason in `why`.
std::optional<Abstract> evaluate(const Value *v, std::string &why);

// Which side of the causal split a proven mask puts where.
enum class Causal { No, Future, Past };  // the select's true region

// Whether `m` is the select on exactly j > i (Future) or j <= i (Past).
Causal causalRegion(const Abstract &m);

// Additive values this negative give exactly zero weight after the softmax's
// max subtraction (exp(x) is 0 in f32 for x < -104; scores of |s| < 1e8 cannot
// lift a -1e9 back): the same numbers as -inf.
constexpr double kHugeNegative = -1e9;

}  // namespace etac::mask
