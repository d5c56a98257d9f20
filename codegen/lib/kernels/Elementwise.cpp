// Elementwise ops: the activations (GELU with Halide's f32 erf, which is
// accurate to the last bits as std::erf is; SiLU), a few unary math ops, and
// the binary ops with ONNX (numpy) broadcasting: operands align from the
// right and a unit dim repeats.
#include <functional>
#include <map>

#include "Kernels.h"

namespace etac::codegen::kernels {

namespace {

// Operand i of the op read at the output's vars, broadcast.
Expr broadcastRead(Builder &b, size_t i, const std::vector<Var> &v) {
  const TensorType &t = b.inType(i), &o = b.outType();
  std::vector<Expr> idx;
  for (size_t h = 0; h < t.rank(); ++h) {
    bool unit = staticExtent(t, hdim(t.rank(), h)) == 1 && staticExtent(o, hdim(o.rank(), h)) != 1;
    idx.push_back(unit ? Expr(0) : Expr(v[h]));
  }
  return b.in(i)(idx);
}

using Unary = std::function<Expr(Expr, const Op &)>;
using Binary = std::function<Expr(Expr, Expr)>;

const std::map<std::string, Unary> &unaryOps() {
  static const std::map<std::string, Unary> ops = {
      {"GELU",
       [](Expr x, const Op &op) {
         if (op.getString("approximate", "none") == "tanh")
           return 0.5f * x * (1.f + Halide::tanh(0.7978845608028654f * (x + 0.044715f * x * x * x)));
         return 0.5f * x * (1.f + Halide::erf(x * 0.7071067811865476f));
       }},
      {"SiLU",
       [](Expr x, const Op &op) {
         float alpha = static_cast<float>(op.getFloat("alpha", 1.0));
         return alpha == 1.f ? x / (1.f + Halide::exp(-x)) : x / (1.f + Halide::exp(-alpha * x));
       }},
      {"Sigmoid", [](Expr x, const Op &) { return 1.f / (1.f + Halide::exp(-x)); }},
      {"Neg", [](Expr x, const Op &) { return -x; }},
      {"Exp", [](Expr x, const Op &) { return Halide::exp(x); }},
      {"Sqrt", [](Expr x, const Op &) { return Halide::sqrt(x); }},
      {"Reciprocal", [](Expr x, const Op &) { return 1.f / x; }},
      {"Tanh", [](Expr x, const Op &) { return Halide::tanh(x); }},
      {"Erf", [](Expr x, const Op &) { return Halide::erf(x); }},
      {"Relu", [](Expr x, const Op &) { return Halide::max(x, Halide::Internal::make_zero(x.type())); }},
      {"Cos", [](Expr x, const Op &) { return Halide::cos(x); }},
      {"Sin", [](Expr x, const Op &) { return Halide::sin(x); }},
  };
  return ops;
}

const std::map<std::string, Binary> &binaryOps() {
  static const std::map<std::string, Binary> ops = {
      {"Add", [](Expr a, Expr b) { return a + b; }},
      {"Sub", [](Expr a, Expr b) { return a - b; }},
      {"Mul", [](Expr a, Expr b) { return a * b; }},
      {"Div", [](Expr a, Expr b) { return a / b; }},  // float only, see below
      {"Max", [](Expr a, Expr b) { return Halide::max(a, b); }},
      {"Min", [](Expr a, Expr b) { return Halide::min(a, b); }},
      {"Pow", [](Expr a, Expr b) { return Halide::pow(a, b); }},
  };
  return ops;
}

}  // namespace

std::optional<Kernel> elementwiseKernel(Builder &b) {
  const Op &op = b.op;
  const TensorType &o = b.outType();
  std::vector<Var> v = Builder::vars(o.rank());
  Func out(op.kind == "GELU" ? "gelu" : "elementwise");
  DType dt = b.inType(0).dtype;
  if (auto u = unaryOps().find(op.kind); u != unaryOps().end()) {
    if (dt != DType::F32 && !(op.kind == "Neg" || op.kind == "Relu")) return std::nullopt;
    out(Builder::exprs(v)) = u->second(b.in(0)(Builder::exprs(v)), op);
  } else if (auto bin = binaryOps().find(op.kind); bin != binaryOps().end()) {
    // Halide's integer division floors; ONNX's truncates: floats only.
    if (dt != DType::F32 && (op.kind == "Div" || op.kind == "Pow")) return std::nullopt;
    out(Builder::exprs(v)) = bin->second(broadcastRead(b, 0, v), broadcastRead(b, 1, v));
  } else {
    return std::nullopt;
  }
  b.schedule = scheduleElementwise(b, out, v, o);
  b.output(out);
  return b.finish();
}

}  // namespace etac::codegen::kernels
