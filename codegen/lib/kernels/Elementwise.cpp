// Elementwise ops: every unary map, the binary, variadic and selection ops
// with ONNX (numpy) broadcasting (operands align from the right and a unit
// dim repeats), and the casts. Each op is one scalar function over Halide
// Exprs in the operands' own element type (f32, f64, the integers; bool is
// u8 0/1; f16 is read as f32 and the result rounded back, as numpy computes
// half-precision ops), written once here and registered by kind.
#include <functional>
#include <limits>
#include <map>

#include "Kernels.h"
#include "etac/ir/OpKinds.h"
#include "etac/ir/OpRegistry.h"

namespace etac::codegen::kernels {

namespace {

using Halide::Internal::make_const;
using Halide::Internal::make_one;
using Halide::Internal::make_zero;

// f16 is storage only: computed as f32 (exact), rounded once at the end.
Expr widened(Expr e) {
  return e.type() == Halide::Float(16) ? Halide::cast<float>(e) : e;
}
Expr narrowed(Expr e, const Builder &b) {
  return b.outType().dtype == DType::F16 ? Halide::cast(Halide::Float(16), e) : e;
}

// Operand i of the op read at the output's vars, broadcast.
Expr broadcastRead(Builder &b, size_t i, const std::vector<Var> &v) {
  const TensorType &t = b.inType(i), &o = b.outType();
  std::vector<Expr> idx;
  for (size_t h = 0; h < t.rank(); ++h) {
    bool unit = staticExtent(t, hdim(t.rank(), h)) == 1 && staticExtent(o, hdim(o.rank(), h)) != 1;
    idx.push_back(unit ? Expr(0) : Expr(v[h]));
  }
  return widened(b.in(i)(idx));
}

// A scalar constant of x's type.
Expr k(const Expr &x, double v) {
  return make_const(x.type(), v);
}
Expr asBool(const Expr &c) {
  return Halide::cast(Halide::UInt(8), c);
}
Expr truthy(const Expr &x) {
  return x != make_zero(x.type());
}
bool isFloatExpr(const Expr &x) {
  return x.type().is_float();
}

using Unary = std::function<Expr(Expr, const Op &)>;
using Binary = std::function<Expr(Expr, Expr, const Op &)>;

Expr hardSigmoid(Expr x, double alpha, double beta) {
  return Halide::clamp(k(x, alpha) * x + k(x, beta), k(x, 0), k(x, 1));
}

// Truncating integer division and the remainders of ONNX Mod (Halide's
// integer / and % are Euclidean).
Expr truncDiv(Expr a, Expr b) {
  Expr q = a / b;  // floor for b > 0, ceil for b < 0 (Euclidean)
  Expr r = a - q * b;
  // Euclidean r is >= 0; a truncating quotient moves toward zero when a < 0.
  return Halide::select(a < 0 && r != 0, Halide::select(b > 0, q + 1, q - 1), q);
}

const std::map<std::string, Unary> &unaryOps() {
  static const std::map<std::string, Unary> ops = {
      {"GELU",
       [](Expr x, const Op &op) {
         if (op.getString("approximate", "none") == "tanh")
           return k(x, 0.5) * x *
                  (k(x, 1) + Halide::tanh(k(x, 0.7978845608028654) * (x + k(x, 0.044715) * x * x * x)));
         return k(x, 0.5) * x * (k(x, 1) + Halide::erf(x * k(x, 0.7071067811865476)));
       }},
      {"SiLU",
       [](Expr x, const Op &op) {
         double alpha = op.getFloat("alpha", 1.0);  // 1.702: QuickGELU
         return alpha == 1.0 ? x / (k(x, 1) + Halide::exp(-x))
                             : x / (k(x, 1) + Halide::exp(-k(x, alpha) * x));
       }},
      {"Sigmoid", [](Expr x, const Op &) { return k(x, 1) / (k(x, 1) + Halide::exp(-x)); }},
      {"Abs", [](Expr x, const Op &) { return x.type().is_uint() ? x : Halide::select(x < k(x, 0), -x, x); }},
      {"Neg", [](Expr x, const Op &) { return -x; }},
      {"Exp", [](Expr x, const Op &) { return Halide::exp(x); }},
      {"Log", [](Expr x, const Op &) { return Halide::log(x); }},
      {"Sqrt", [](Expr x, const Op &) { return Halide::sqrt(x); }},
      {"Reciprocal", [](Expr x, const Op &) { return k(x, 1) / x; }},
      {"Tanh", [](Expr x, const Op &) { return Halide::tanh(x); }},
      {"Erf",
       [](Expr x, const Op &) {
         // Halide's erf is f32; integers go through it as the evaluator's
         // std::erf does through double.
         if (x.type() == Halide::Float(32)) return Halide::erf(x);
         return Halide::cast(x.type(), Halide::erf(Halide::cast<float>(x)));
       }},
      {"Relu", [](Expr x, const Op &) { return Halide::select(x < k(x, 0), k(x, 0), x); }},
      {"Cos", [](Expr x, const Op &) { return Halide::cos(x); }},
      {"Sin", [](Expr x, const Op &) { return Halide::sin(x); }},
      {"Tan", [](Expr x, const Op &) { return Halide::tan(x); }},
      {"Asin", [](Expr x, const Op &) { return Halide::asin(x); }},
      {"Acos", [](Expr x, const Op &) { return Halide::acos(x); }},
      {"Atan", [](Expr x, const Op &) { return Halide::atan(x); }},
      {"Sinh", [](Expr x, const Op &) { return Halide::sinh(x); }},
      {"Cosh", [](Expr x, const Op &) { return Halide::cosh(x); }},
      {"Asinh", [](Expr x, const Op &) { return Halide::asinh(x); }},
      {"Acosh", [](Expr x, const Op &) { return Halide::acosh(x); }},
      {"Atanh", [](Expr x, const Op &) { return Halide::atanh(x); }},
      {"LeakyRelu",
       [](Expr x, const Op &op) { return Halide::select(x < k(x, 0), k(x, attrFloat(op, "alpha")) * x, x); }},
      {"Elu",
       [](Expr x, const Op &op) {
         return Halide::select(x < k(x, 0), k(x, attrFloat(op, "alpha")) * (Halide::exp(x) - k(x, 1)), x);
       }},
      {"Selu",
       [](Expr x, const Op &op) {
         double alpha = attrFloat(op, "alpha");
         double gamma = attrFloat(op, "gamma");
         return k(x, gamma) * Halide::select(x <= k(x, 0), k(x, alpha) * (Halide::exp(x) - k(x, 1)), x);
       }},
      {"Celu",
       [](Expr x, const Op &op) {
         double alpha = attrFloat(op, "alpha");
         return Halide::select(x >= k(x, 0), x, k(x, alpha) * (Halide::exp(x / k(x, alpha)) - k(x, 1)));
       }},
      {"HardSigmoid",
       [](Expr x, const Op &op) { return hardSigmoid(x, attrFloat(op, "alpha"), attrFloat(op, "beta")); }},
      {"HardSwish", [](Expr x, const Op &) { return x * hardSigmoid(x, 1.0 / 6, 0.5); }},
      {"Softplus",
       [](Expr x, const Op &) {
         return Halide::select(x > k(x, 0), x + Halide::log(k(x, 1) + Halide::exp(-x)),
                               Halide::log(k(x, 1) + Halide::exp(x)));
       }},
      {"Softsign", [](Expr x, const Op &) { return x / (k(x, 1) + Halide::abs(x)); }},
      {"ThresholdedRelu",
       [](Expr x, const Op &op) { return Halide::select(x > k(x, attrFloat(op, "alpha")), x, k(x, 0)); }},
      {"Floor", [](Expr x, const Op &) { return Halide::floor(x); }},
      {"Ceil", [](Expr x, const Op &) { return Halide::ceil(x); }},
      {"Round", [](Expr x, const Op &) { return Halide::round(x); }},  // half to even
      {"Sign",
       [](Expr x, const Op &) {
         Expr s = Halide::select(x > k(x, 0), k(x, 1), x < k(x, 0), k(x, -1), k(x, 0));
         return isFloatExpr(x) ? Halide::select(Halide::is_nan(x), x, s) : s;
       }},
      {"Not", [](Expr x, const Op &) { return asBool(!truthy(x)); }},
      {"IsNaN", [](Expr x, const Op &) { return asBool(Halide::is_nan(x)); }},
      {"IsInf",
       [](Expr x, const Op &op) {
         bool neg = op.getInt("detect_negative", 1) != 0, pos = op.getInt("detect_positive", 1) != 0;
         Expr inf = Halide::is_inf(x);
         return asBool(inf && ((x > k(x, 0) && pos) || (x < k(x, 0) && neg)));
       }},
      {"Shrink",
       [](Expr x, const Op &op) {
         double lambd = attrFloat(op, "lambd"), bias = attrFloat(op, "bias");
         return Halide::select(x<k(x, -lambd), x + k(x, bias), x> k(x, lambd), x - k(x, bias), k(x, 0));
       }},
  };
  return ops;
}

}  // namespace

Expr activation(const Op &op, Expr x) {
  std::string a = op.getString("activation", "");
  return a.empty() ? x : unaryOps().at(a)(x, op);
}

namespace {

// Python's remainder (sign of the divisor) from Halide's Euclidean one.
Expr pyMod(Expr a, Expr b) {
  Expr r = a % b;
  return Halide::select(r != 0 && b < 0, r + b, r);
}

const std::map<std::string, Binary> &binaryOps() {
  static const std::map<std::string, Binary> ops = {
      {"Add", [](Expr a, Expr b, const Op &) { return a + b; }},
      {"Sub", [](Expr a, Expr b, const Op &) { return a - b; }},
      {"Mul", [](Expr a, Expr b, const Op &) { return a * b; }},
      {"Div", [](Expr a, Expr b, const Op &) { return isFloatExpr(a) ? a / b : truncDiv(a, b); }},
      {"Mod",
       [](Expr a, Expr b, const Op &op) {
         if (isFloatExpr(a)) return a - b * Halide::trunc(a / b);  // fmod=1 (the only float mode)
         if (op.getInt("fmod", 0)) return a - truncDiv(a, b) * b;
         return pyMod(a, b);
       }},
      {"Pow",
       [](Expr a, Expr b, const Op &) {
         if (isFloatExpr(a)) return Halide::pow(a, Halide::cast(a.type(), b));
         return Halide::cast(a.type(), Halide::pow(Halide::cast<double>(a), Halide::cast<double>(b)));
       }},
      {"Max", [](Expr a, Expr b, const Op &) { return Halide::max(a, b); }},
      {"Min", [](Expr a, Expr b, const Op &) { return Halide::min(a, b); }},
      {"Equal", [](Expr a, Expr b, const Op &) { return asBool(a == b); }},
      {"Less", [](Expr a, Expr b, const Op &) { return asBool(a < b); }},
      {"Greater", [](Expr a, Expr b, const Op &) { return asBool(a > b); }},
      {"LessOrEqual", [](Expr a, Expr b, const Op &) { return asBool(a <= b); }},
      {"GreaterOrEqual", [](Expr a, Expr b, const Op &) { return asBool(a >= b); }},
      {"And", [](Expr a, Expr b, const Op &) { return asBool(truthy(a) && truthy(b)); }},
      {"Or", [](Expr a, Expr b, const Op &) { return asBool(truthy(a) || truthy(b)); }},
      {"Xor", [](Expr a, Expr b, const Op &) { return asBool(truthy(a) != truthy(b)); }},
      {"BitShift",
       [](Expr a, Expr b, const Op &op) {
         int bits = a.type().bits();
         Expr n = Halide::cast(a.type(), b);
         Expr s = op.getString("direction", "") == "LEFT" ? a << n : a >> n;
         return Halide::select(b >= bits, make_zero(a.type()), s);
       }},
      {"PRelu", [](Expr x, Expr s, const Op &) { return Halide::select(x < k(x, 0), s * x, x); }},
  };
  return ops;
}

// Max / Min / Sum / Mean over any number of operands.
const std::map<std::string, std::function<Expr(Expr, Expr)>> &variadicOps() {
  static const std::map<std::string, std::function<Expr(Expr, Expr)>> ops = {
      {"Max", [](Expr a, Expr b) { return Halide::max(a, b); }},
      {"Min", [](Expr a, Expr b) { return Halide::min(a, b); }},
      {"Sum", [](Expr a, Expr b) { return a + b; }},
      {"Mean", [](Expr a, Expr b) { return a + b; }},
  };
  return ops;
}

// The Halide conversion of ONNX Cast: to bool means != 0, float to
// integer truncates (Halide's cast does).
Expr castTo(Expr x, DType to) {
  if (to == DType::Bool) return asBool(truthy(x));
  return Halide::cast(halideType(to), x);
}

std::optional<HalideKernel> finishElementwise(Builder &b, Func out, const std::vector<Var> &v) {
  b.schedule = scheduleElementwise(b, out, v, b.outType());
  b.output(out);
  return b.finish();
}

std::optional<HalideKernel> unaryKernel(Builder &b) {
  std::vector<Var> v = Builder::vars(b.outType().rank());
  Func out(b.op.kind == kind::GELU ? "gelu" : "elementwise");
  out(Builder::exprs(v)) = narrowed(unaryOps().at(b.op.kind)(widened(b.in(0)(Builder::exprs(v))), b.op), b);
  return finishElementwise(b, out, v);
}

std::optional<HalideKernel> binaryKernel(Builder &b) {
  const Op &op = b.op;
  if (variadicOps().count(op.kind) && op.inputs.size() != 2) {
    std::vector<Var> v = Builder::vars(b.outType().rank());
    Expr acc = broadcastRead(b, 0, v);
    for (size_t i = 1; i < op.inputs.size(); ++i)
      acc = variadicOps().at(op.kind)(acc, broadcastRead(b, i, v));
    if (op.kind == kind::Mean) acc = acc / k(acc, double(op.inputs.size()));
    Func out("elementwise");
    out(Builder::exprs(v)) = narrowed(acc, b);
    return finishElementwise(b, out, v);
  }
  std::vector<Var> v = Builder::vars(b.outType().rank());
  Func out("elementwise");
  Expr e = binaryOps().count(op.kind)
               ? binaryOps().at(op.kind)(broadcastRead(b, 0, v), broadcastRead(b, 1, v), op)
               : variadicOps().at(op.kind)(broadcastRead(b, 0, v), broadcastRead(b, 1, v));
  if (op.kind == kind::Mean) e = e / k(e, 2);
  out(Builder::exprs(v)) = narrowed(e, b);
  return finishElementwise(b, out, v);
}

std::optional<HalideKernel> whereKernel(Builder &b) {
  std::vector<Var> v = Builder::vars(b.outType().rank());
  Func out("where");
  out(Builder::exprs(v)) = narrowed(
      Halide::select(truthy(broadcastRead(b, 0, v)), broadcastRead(b, 1, v), broadcastRead(b, 2, v)), b);
  return finishElementwise(b, out, v);
}

// Clip's bounds are scalars read at run time; absent ones do not clip.
std::optional<HalideKernel> clipKernel(Builder &b) {
  std::vector<Var> v = Builder::vars(b.outType().rank());
  Expr x = widened(b.in(0)(Builder::exprs(v)));
  auto scalar = [&](size_t i) {
    std::vector<Expr> zero(b.inType(i).rank(), Expr(0));
    return widened(b.in(i)(zero));
  };
  // min(max(x, lo), hi) written with selects so that NaN passes through.
  if (b.has(1)) x = Halide::select(x < scalar(1), scalar(1), x);
  if (b.has(2)) x = Halide::select(x > scalar(2), scalar(2), x);
  Func out("clip");
  out(Builder::exprs(v)) = narrowed(x, b);
  return finishElementwise(b, out, v);
}

std::optional<HalideKernel> castKernel(Builder &b) {
  std::vector<Var> v = Builder::vars(b.outType().rank());
  Func out("cast");
  out(Builder::exprs(v)) = castTo(b.in(0)(Builder::exprs(v)), b.outType().dtype);
  return finishElementwise(b, out, v);
}

// Inference-mode Dropout: the input, and an all-true mask if asked for.
std::optional<HalideKernel> dropoutKernel(Builder &b) {
  std::vector<Var> v = Builder::vars(b.outType().rank());
  Func out("dropout");
  out(Builder::exprs(v)) = b.in(0)(Builder::exprs(v));
  b.schedule = scheduleElementwise(b, out, v, b.outType());
  b.output(out);
  if (b.op.outputs.size() > 1) {
    Func mask("mask");
    mask(Builder::exprs(v)) = Halide::cast(Halide::UInt(8), 1);
    b.output(mask);
  }
  return b.finish();
}

// Identity or a copy: the generated code aliases views, but an Identity
// between a graph input and output must still move the bytes.
std::optional<HalideKernel> copyKernel(Builder &b) {
  std::vector<Var> v = Builder::vars(b.outType().rank());
  Func out("copy");
  out(Builder::exprs(v)) = b.in(0)(Builder::exprs(v));
  return finishElementwise(b, out, v);
}

}  // namespace

void addElementwiseKernels(KernelTable &t) {
  for (const auto &[kind, f] : unaryOps()) {
    bool f32Only = kind == kind::GELU || kind == kind::SiLU;
    t[kind] = {unaryKernel, f32Only, !f32Only};
  }
  for (const auto &[kind, f] : binaryOps()) t[kind] = {binaryKernel, false, true};
  for (const auto &[kind, f] : variadicOps()) t[kind] = {binaryKernel, false, true};
  t["Where"] = {whereKernel, false, true};
  t["Clip"] = {clipKernel, false, true};
  t["Cast"] = {castKernel, false, true};
  t["CastLike"] = {castKernel, false, true};
  t["Dropout"] = {dropoutKernel};
  (void)copyKernel;
}

}  // namespace etac::codegen::kernels
