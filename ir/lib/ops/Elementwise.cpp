// Elementwise op definitions: unary maps, numpy-broadcasting binary and
// variadic ops, comparisons and logic, Where, Clip, Cast/CastLike, Dropout.
//
// On shape values (OpRegistry.h) the integer arithmetic, comparisons, Where,
// Max/Min and the casts compute elementwise on Dims: affine results stay
// symbolic (Mul by a constant, Div only when exact), anything else and every
// comparison that is not provable becomes unknown.
#include <climits>
#include <string>
#include <vector>

#include "OpUtil.h"

namespace etac {
namespace {

using ops::broadcastTypes;
using ops::provablyLE;
using ops::requireSameDType;
using ops::withDType;

// ---- shape values ----

using ValueFn = Dim (*)(const std::vector<Dim> &args);

// Result 0's shape value, elementwise from those of operands [first, last)
// broadcast against each other (all of rank <= 1: one element repeats); an
// operand whose value is not known contributes unknown elements.
void elementwiseValue(InferContext &c, ValueFn f, size_t first = 0, size_t last = SIZE_MAX) {
  if (!f || c.results.empty() || !carriesShapeValue(c.results[0])) return;
  size_t n = *c.results[0].numElements();
  std::vector<ShapeValue> vals;
  for (size_t i = first; i < std::min(last, c.numInputs()); ++i) {
    std::optional<ShapeValue> v = ops::shapeValueOrUnknown(c, i);
    if (!v || (v->size() != 1 && v->size() != n)) return;
    vals.push_back(std::move(*v));
  }
  ShapeValue out;
  std::vector<Dim> args(vals.size());
  for (size_t k = 0; k < n; ++k) {
    for (size_t j = 0; j < vals.size(); ++j) args[j] = vals[j][vals[j].size() == 1 ? 0 : k];
    out.push_back(f(args));
  }
  c.setResultValue(0, std::move(out));
}

bool anyUnknown(const std::vector<Dim> &args) {
  for (const Dim &d : args)
    if (d.isUnknown()) return true;
  return false;
}

// Integer arithmetic on dims; constants are checked for int64 overflow.
Dim addValue(const std::vector<Dim> &a) {
  int64_t r;
  if (a[0].isConstant() && a[1].isConstant())
    return __builtin_add_overflow(a[0].value(), a[1].value(), &r) ? Dim::unknown() : Dim(r);
  return a[0] + a[1];
}
Dim subValue(const std::vector<Dim> &a) {
  int64_t r;
  if (a[0].isConstant() && a[1].isConstant())
    return __builtin_sub_overflow(a[0].value(), a[1].value(), &r) ? Dim::unknown() : Dim(r);
  return a[0] - a[1];
}
Dim mulValue(const std::vector<Dim> &a) {
  int64_t r;
  if (a[0].isConstant() && a[1].isConstant())
    return __builtin_mul_overflow(a[0].value(), a[1].value(), &r) ? Dim::unknown() : Dim(r);
  return a[0] * a[1];  // affine only if one side is constant
}
// Truncating integer division; a symbolic dividend only when exact.
Dim divValue(const std::vector<Dim> &a) {
  if (!a[1].isConstant() || a[1].value() == 0) return Dim::unknown();
  int64_t d = a[1].value();
  if (!a[0].isConstant()) return a[0].divExact(d);
  if (a[0].value() == INT64_MIN && d == -1) return Dim::unknown();
  return a[0].value() / d;
}
Dim negValue(const std::vector<Dim> &a) {
  return subValue({Dim(0), a[0]});
}
Dim identityValue(const std::vector<Dim> &a) {
  return a[0];
}

// Comparisons: 1 or 0 when provable (symbols are at least 1), else unknown.
Dim lessValue(const Dim &a, const Dim &b, bool orEqual) {
  if (a.isUnknown() || b.isUnknown()) return Dim::unknown();
  if (provablyLE(orEqual ? a : a + Dim(1), b)) return 1;
  if (provablyLE(orEqual ? b + Dim(1) : b, a)) return 0;
  return Dim::unknown();
}
Dim equalValue(const std::vector<Dim> &a) {
  if (anyUnknown(a)) return Dim::unknown();
  if (a[0] == a[1]) return 1;
  if (provablyLE(a[0] + Dim(1), a[1]) || provablyLE(a[1] + Dim(1), a[0])) return 0;
  return Dim::unknown();
}
// The larger (or smaller) of two dims where that is provable, else unknown.
Dim extremum(const Dim &a, const Dim &b, bool larger) {
  if (a.isUnknown() || b.isUnknown()) return Dim::unknown();
  if (provablyLE(a, b)) return larger ? b : a;
  if (provablyLE(b, a)) return larger ? a : b;
  return Dim::unknown();
}
Dim maxValue(const std::vector<Dim> &a) {
  Dim m = a[0];
  for (size_t i = 1; i < a.size(); ++i) m = extremum(m, a[i], true);
  return m;
}
Dim minValue(const std::vector<Dim> &a) {
  Dim m = a[0];
  for (size_t i = 1; i < a.size(); ++i) m = extremum(m, a[i], false);
  return m;
}
// cond ? x : y; also x when both are the same.
Dim whereValue(const std::vector<Dim> &a) {
  if (a[0].isConstant()) return a[0].value() != 0 ? a[1] : a[2];
  return a[1] == a[2] ? a[1] : Dim::unknown();
}
Dim notValue(const std::vector<Dim> &a) {
  return a[0].isConstant() ? Dim(a[0].value() == 0 ? 1 : 0) : Dim::unknown();
}
// Integer to bool: non-zero is true; a dim provably >= 1 (or <= -1) is.
Dim toBoolValue(const std::vector<Dim> &a) {
  if (a[0].isConstant()) return a[0].value() != 0 ? 1 : 0;
  return provablyLE(Dim(1), a[0]) || provablyLE(a[0], Dim(-1)) ? Dim(1) : Dim::unknown();
}

// A Cast of a shape value to i32, i64 (the elements, dropped if out of range)
// or bool; casts from floats carry nothing.
void castValue(InferContext &c, DType to) {
  if (isFloat(c.in(0).dtype)) return;
  elementwiseValue(c, to == DType::Bool && c.in(0).dtype != DType::Bool ? toBoolValue : identityValue, 0, 1);
}

// The element types an operand admits (ONNX type constraints, grouped).
enum class Types { Float, Signed, Numeric, Unsigned, Bool, Any };

bool admits(Types cls, DType t) {
  switch (cls) {
    case Types::Float:
      return isFloat(t);
    case Types::Signed:
      return isFloat(t) || isSigned(t);
    case Types::Numeric:
      return t != DType::Bool;
    case Types::Unsigned:
      return !isFloat(t) && !isSigned(t) && t != DType::Bool;
    case Types::Bool:
      return t == DType::Bool;
    case Types::Any:
      return true;
  }
  return false;
}

const char *describe(Types cls) {
  switch (cls) {
    case Types::Float:
      return "a floating-point type";
    case Types::Signed:
      return "a floating-point or signed integer type";
    case Types::Numeric:
      return "a numeric type";
    case Types::Unsigned:
      return "an unsigned integer type";
    case Types::Bool:
      return "bool";
    case Types::Any:
      return "any type";
  }
  return "?";
}

// Requires operands [first, last) (the present ones) to have element types in `cls`.
void requireTypes(InferContext &c, Types cls, size_t first = 0, size_t last = SIZE_MAX) {
  for (size_t i = first; i < std::min(last, c.numInputs()); ++i)
    if (c.has(i) && !admits(cls, c.in(i).dtype))
      c.error("operand " + std::to_string(i) + " has element type " + dtypeName(c.in(i).dtype) +
              ", expected " + describe(cls));
}

// Requires operand i, when present, to hold exactly one element (a scalar,
// or a one-element tensor as some exporters write it).
void requireSingleElement(InferContext &c, size_t i, const char *what) {
  if (!c.has(i) || !c.in(i).ranked) return;
  for (const Dim &d : c.in(i).dims)
    if (d.isConstant() && d.value() != 1)
      c.error(std::string(what) + " must be a scalar, got " + c.in(i).str());
}

// An optional float attribute with ONNX's default (the float32 value where
// ONNX gives one).
AttrSpec floatAttr(const char *name, double dflt) {
  return {name, AttrKind::Float, false, Attribute(dflt)};
}
AttrSpec intAttr(const char *name) {
  return {name, AttrKind::Int};
}

// ---- unary ----

struct UnarySpec {
  const char *name;
  Types types;
  std::vector<AttrSpec> attrs;
  const char *summary;
  bool toBool = false;      // predicate (IsNaN, IsInf): result is bool
  ValueFn value = nullptr;  // on shape values
};

void addUnary(OpRegistry &r, const UnarySpec &s) {
  bool toBool = s.toBool;
  Types types = s.types;
  ValueFn value = s.value;
  r.add(OpDef{s.name, 1, 1, 1, 1, s.attrs,
              [=](InferContext &c) {
                requireTypes(c, types);
                const TensorType &x = c.in(0);
                c.results.push_back(toBool ? withDType(x, DType::Bool) : x);
                elementwiseValue(c, value);
              },
              s.summary});
}

void registerUnary(OpRegistry &r) {
  const UnarySpec specs[] = {
      {"Abs", Types::Numeric, {}, "|x|"},
      {"Neg", Types::Signed, {}, "-x", false, negValue},
      {"Sqrt", Types::Float, {}, "square root"},
      {"Reciprocal", Types::Float, {}, "1/x"},
      {"Exp", Types::Float, {}, "e^x"},
      {"Log", Types::Float, {}, "natural logarithm"},
      {"Erf", Types::Numeric, {}, "error function"},
      {"Tanh", Types::Float, {}, "hyperbolic tangent"},
      {"Sigmoid", Types::Float, {}, "1/(1+e^-x)"},
      {"Sin", Types::Float, {}, "sine"},
      {"Cos", Types::Float, {}, "cosine"},
      {"Tan", Types::Float, {}, "tangent"},
      {"Asin", Types::Float, {}, "arcsine"},
      {"Acos", Types::Float, {}, "arccosine"},
      {"Atan", Types::Float, {}, "arctangent"},
      {"Sinh", Types::Float, {}, "hyperbolic sine"},
      {"Cosh", Types::Float, {}, "hyperbolic cosine"},
      {"Asinh", Types::Float, {}, "inverse hyperbolic sine"},
      {"Acosh", Types::Float, {}, "inverse hyperbolic cosine"},
      {"Atanh", Types::Float, {}, "inverse hyperbolic tangent"},
      {"Relu", Types::Signed, {}, "max(x, 0)"},
      {"LeakyRelu", Types::Float, {floatAttr("alpha", 0.01)}, "x < 0 ? alpha*x : x"},
      {"Elu", Types::Float, {floatAttr("alpha", 1.0)}, "x < 0 ? alpha*(e^x-1) : x"},
      {"Selu",
       Types::Float,
       {floatAttr("alpha", 1.67326319217681884765625), floatAttr("gamma", 1.05070102214813232421875)},
       "gamma * (x <= 0 ? alpha*(e^x-1) : x)"},
      {"Celu", Types::Float, {floatAttr("alpha", 1.0)}, "max(0,x) + min(0, alpha*(e^(x/alpha)-1))"},
      {"HardSigmoid",
       Types::Float,
       {floatAttr("alpha", 0.2), floatAttr("beta", 0.5)},
       "clamp(alpha*x+beta, 0, 1)"},
      {"HardSwish", Types::Float, {}, "x * clamp(x/6+1/2, 0, 1)"},
      {"Softplus", Types::Float, {}, "log(e^x + 1)"},
      {"Softsign", Types::Float, {}, "x/(1+|x|)"},
      {"Shrink",
       Types::Float,
       {floatAttr("lambd", 0.5), floatAttr("bias", 0.0)},
       "x < -lambd ? x + bias : x > lambd ? x - bias : 0"},
      {"ThresholdedRelu", Types::Float, {floatAttr("alpha", 1.0)}, "x > alpha ? x : 0"},
      {"Floor", Types::Float, {}, "round down"},
      {"Ceil", Types::Float, {}, "round up"},
      {"Round", Types::Float, {}, "round half to even"},
      {"Sign", Types::Numeric, {}, "-1, 0 or 1"},
      {"Not", Types::Bool, {}, "logical not", false, notValue},
      {"IsNaN", Types::Float, {}, "x is NaN", true},
      {"IsInf",
       Types::Float,
       {intAttr("detect_negative"), intAttr("detect_positive")},
       "x is +inf / -inf (as selected)",
       true},
      {"Identity", Types::Any, {}, "x", false, identityValue},
  };
  for (const UnarySpec &s : specs) addUnary(r, s);
}

// ---- broadcasting binary and variadic ----

enum class Result { SameType, Bool };

void addBroadcasting(OpRegistry &r, const char *name, int minIn, int maxIn, Types types, Result res,
                     std::vector<AttrSpec> attrs, const char *summary, ValueFn value) {
  r.add(OpDef{name, minIn, maxIn, 1, 1, std::move(attrs),
              [=](InferContext &c) {
                requireTypes(c, types);
                requireSameDType(c);
                TensorType t = broadcastTypes(c);
                c.results.push_back(res == Result::Bool ? withDType(t, DType::Bool) : t);
                elementwiseValue(c, value);
              },
              summary});
}

void registerBroadcasting(OpRegistry &r) {
  struct Spec {
    const char *name;
    int minIn, maxIn;
    Types types;
    Result result;
    const char *summary;
    ValueFn value = nullptr;  // on shape values
  };
  auto less = [](const std::vector<Dim> &a) { return lessValue(a[0], a[1], false); };
  auto greater = [](const std::vector<Dim> &a) { return lessValue(a[1], a[0], false); };
  auto lessOrEqual = [](const std::vector<Dim> &a) { return lessValue(a[0], a[1], true); };
  auto greaterOrEqual = [](const std::vector<Dim> &a) { return lessValue(a[1], a[0], true); };
  const Spec specs[] = {
      {"Add", 2, 2, Types::Numeric, Result::SameType, "a + b", addValue},
      {"Sub", 2, 2, Types::Numeric, Result::SameType, "a - b", subValue},
      {"Mul", 2, 2, Types::Numeric, Result::SameType, "a * b", mulValue},
      {"Div", 2, 2, Types::Numeric, Result::SameType, "a / b (integers truncate toward zero)", divValue},
      {"Equal", 2, 2, Types::Any, Result::Bool, "a == b", equalValue},
      {"Less", 2, 2, Types::Numeric, Result::Bool, "a < b", less},
      {"Greater", 2, 2, Types::Numeric, Result::Bool, "a > b", greater},
      {"LessOrEqual", 2, 2, Types::Numeric, Result::Bool, "a <= b", lessOrEqual},
      {"GreaterOrEqual", 2, 2, Types::Numeric, Result::Bool, "a >= b", greaterOrEqual},
      {"And", 2, 2, Types::Bool, Result::Bool, "a && b"},
      {"Or", 2, 2, Types::Bool, Result::Bool, "a || b"},
      {"Xor", 2, 2, Types::Bool, Result::Bool, "a != b"},
      {"Max", 1, -1, Types::Numeric, Result::SameType, "elementwise maximum of the operands", maxValue},
      {"Min", 1, -1, Types::Numeric, Result::SameType, "elementwise minimum of the operands", minValue},
      {"Sum", 1, -1, Types::Float, Result::SameType, "elementwise sum of the operands"},
      {"Mean", 1, -1, Types::Float, Result::SameType, "elementwise mean of the operands"},
  };
  for (const Spec &s : specs)
    addBroadcasting(r, s.name, s.minIn, s.maxIn, s.types, s.result, {}, s.summary, s.value);

  r.add(OpDef{"Mod",
              2,
              2,
              1,
              1,
              {intAttr("fmod")},
              [](InferContext &c) {
                requireTypes(c, Types::Numeric);
                requireSameDType(c);
                if (isFloat(c.in(0).dtype) && c.op.getInt("fmod", 0) != 1)
                  c.error("floating-point Mod requires fmod=1");
                c.results.push_back(broadcastTypes(c));
              },
              "remainder: sign of the divisor (fmod=0) or of the dividend (fmod=1)"});

  r.add(OpDef{"BitShift",
              2,
              2,
              1,
              1,
              {{"direction", AttrKind::String, true}},
              [](InferContext &c) {
                requireTypes(c, Types::Unsigned);
                requireSameDType(c);
                std::string dir = c.op.getString("direction", "");
                if (dir != "LEFT" && dir != "RIGHT")
                  c.error("direction must be LEFT or RIGHT, got '" + dir + "'");
                c.results.push_back(broadcastTypes(c));
              },
              "x << y or x >> y"});

  // Base and exponent may differ in type; the result has the base's.
  r.add(OpDef{"Pow",
              2,
              2,
              1,
              1,
              {},
              [](InferContext &c) {
                requireTypes(c, Types::Numeric);
                c.results.push_back(broadcastTypes(c));
              },
              "x^y, in the type of x"});
}

// True if `from` broadcasts to `to` without changing it (unidirectional
// broadcasting); undecidable symbolic dims are given the benefit of the doubt.
bool broadcastsTo(const TensorType &from, const TensorType &to) {
  if (!from.ranked || !to.ranked) return true;
  if (from.rank() > to.rank()) return false;
  size_t off = to.rank() - from.rank();
  for (size_t i = 0; i < from.rank(); ++i) {
    const Dim &f = from.dims[i], &t = to.dims[off + i];
    if (f.isConstant() && f.value() != 1 && t.isConstant() && f != t) return false;
  }
  return true;
}

void registerSelections(OpRegistry &r) {
  r.add(OpDef{"PRelu",
              2,
              2,
              1,
              1,
              {},
              [](InferContext &c) {
                requireTypes(c, Types::Numeric);
                requireSameDType(c);
                if (!broadcastsTo(c.in(1), c.in(0)))
                  c.error("slope " + c.in(1).str() + " does not broadcast to input " + c.in(0).str());
                c.results.push_back(c.in(0));
              },
              "x < 0 ? slope*x : x, slope broadcast to x"});

  r.add(OpDef{"Where",
              3,
              3,
              1,
              1,
              {},
              [](InferContext &c) {
                requireTypes(c, Types::Bool, 0, 1);
                requireSameDType(c, 1, 3);
                c.results.push_back(withDType(broadcastTypes(c), c.in(1).dtype));
                elementwiseValue(c, whereValue);
              },
              "cond ? x : y, broadcasting all three"});

  r.add(OpDef{"Clip",
              1,
              3,
              1,
              1,
              {},
              [](InferContext &c) {
                requireTypes(c, Types::Numeric);
                requireSameDType(c);
                requireSingleElement(c, 1, "min");
                requireSingleElement(c, 2, "max");
                c.results.push_back(c.in(0));
              },
              "min(max(x, min), max); absent bounds do not clip"});
}

void registerConversions(OpRegistry &r) {
  r.add(OpDef{"Cast",
              1,
              1,
              1,
              1,
              {{"to", AttrKind::Type, true}},
              [](InferContext &c) {
                c.results.push_back(withDType(c.in(0), c.op.getType("to")));
                castValue(c, c.op.getType("to"));
              },
              "element type conversion (float to integer truncates)"});
  r.add(OpDef{"CastLike",
              2,
              2,
              1,
              1,
              {},
              [](InferContext &c) {
                c.results.push_back(withDType(c.in(0), c.in(1).dtype));
                castValue(c, c.in(1).dtype);
              },
              "Cast to the element type of the second operand"});

  // Inference-mode Dropout is the identity (mask all true). Training mode with
  // a non-zero ratio is random, which we do not model.
  r.add(OpDef{"Dropout",
              1,
              3,
              1,
              2,
              {intAttr("seed")},
              [](InferContext &c) {
                requireTypes(c, Types::Float, 0, 2);
                requireTypes(c, Types::Bool, 2, 3);
                requireSingleElement(c, 1, "ratio");
                requireSingleElement(c, 2, "training_mode");
                const Tensor *training = c.constant(2), *ratio = c.constant(1);
                bool zeroRatio = ratio && ratio->numel() == 1 && ratio->getDouble(0) == 0.0;
                if (training && training->numel() == 1 && training->getInt(0) != 0 && !zeroRatio)
                  c.error("training-mode Dropout is random and not supported");
                const TensorType &x = c.in(0);
                c.results.push_back(x);
                if (c.op.outputs.size() > 1) c.results.push_back(withDType(x, DType::Bool));
              },
              "identity at inference (optional all-true mask)"});
}

}  // namespace

void registerElementwiseOps(OpRegistry &r) {
  std::vector<std::string> before = r.names();
  registerUnary(r);
  registerBroadcasting(r);
  registerSelections(r);
  registerConversions(r);
  // All element-wise, one FLOP per result element, but the ones that only
  // move or convert data; Identity is a view.
  for (const std::string &k : ops::addedSince(r, before)) r.describe(k, kElementwise, perResultElement(1));
  for (const char *k : {"Identity", "Cast", "CastLike", "Dropout"}) {
    r.at(k).cost = nullptr;
    r.describe(k, kNoArithmetic);
  }
  r.describe("Identity", kView);
}

}  // namespace etac
