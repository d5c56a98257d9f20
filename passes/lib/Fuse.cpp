// The fusion passes: each replaces one building block of the exported model,
// recognised by the structure of its op tree (Pattern.h), by one etac op
// (ir/lib/ops/Etac.cpp). The forms matched are those of the ETA-VLA export
// (models/export.py) and their common alternates.
//   fuse-rmsnorm  Pow(x,2) -> ReduceMean(-1) -> Add(eps) -> Sqrt -> 1/. or x/. -> Mul(weight)
//   fuse-gelu     x*0.5*(1+erf(x/sqrt 2)) and 0.5*x*(1+tanh(sqrt(2/pi)*(x+0.044715 x^3)))
//   fuse-silu     x * Sigmoid(x)
//   fuse-linear   MatMul(x, W[K,N] constant) (+ b[N] constant)
//   fuse-swiglu   Linear(SiLU(Linear(x, Wg)) * Linear(x, Wu), Wd), after fuse-linear and fuse-silu
//   fuse-layernorm (x - mean(x)) / sqrt(mean((x - mean(x))^2) + eps) * w (+ b), over the last axis,
//                 into ONNX LayerNormalization (axis -1)
#include <cmath>

#include "Pattern.h"
#include "etac/passes/Pass.h"

namespace etac {

namespace {

using namespace pattern;

class FusePass : public Pass {
 public:
  FusePass(std::string name, std::string description, std::vector<Rewrite> rewrites,
           std::vector<std::string> needs = {}, std::vector<std::string> establishes = {})
      : name_(std::move(name)),
        description_(std::move(description)),
        rewrites_(std::move(rewrites)),
        needs_(std::move(needs)),
        establishes_(std::move(establishes)) {}
  std::string name() const override { return name_; }
  std::string description() const override { return description_; }
  std::vector<std::string> needs() const override { return needs_; }
  std::vector<std::string> establishes() const override { return establishes_; }
  bool run(Graph &g) override { return applyRewrites(g, rewrites_) > 0; }

 private:
  std::string name_, description_;
  std::vector<Rewrite> rewrites_;
  std::vector<std::string> needs_, establishes_;
};

// The replacement `kind` with the captured values `names` as operands.
std::function<std::optional<Replacement>(const Match &)> replaceBy(std::string kind, std::vector<std::string> names,
                                                                   std::map<std::string, Attribute> attrs = {}) {
  return [=](const Match &m) -> std::optional<Replacement> {
    Replacement r{kind, {}, attrs};
    for (const std::string &n : names) r.inputs.push_back(m.value(n));
    return r;
  };
}

bool floatValue(const Value &v) { return isFloat(v.type.dtype); }
bool rankIs(const Value &v, size_t r) { return v.type.ranked && v.type.rank() == r; }

// ---- fuse-linear ----

std::vector<Rewrite> linearRewrites() {
  P x = any("x", floatValue);
  P w = constant("W", [](const Tensor &t) { return t.rank() == 2; });
  P b = constant("b", [](const Tensor &t) { return t.rank() == 1; });
  return {{op("Add", {op("MatMul", {x, w}), b}), replaceBy("Linear", {"x", "W", "b"})},
          {op("MatMul", {x, w}), replaceBy("Linear", {"x", "W"})}};
}

// ---- fuse-rmsnorm ----

// ReduceMean over the last axis only, keeping it.
bool meanOverLastAxis(const Op &o) {
  const Value *in = o.input(0);
  if (!in || !in->type.ranked || o.getInt("keepdims", 1) != 1 || !o.hasAttr("axes")) return false;
  std::vector<int64_t> axes = o.getInts("axes");
  int64_t last = static_cast<int64_t>(in->type.rank()) - 1;
  return axes.size() == 1 && (axes[0] == -1 || axes[0] == last);
}

std::vector<Rewrite> rmsNormRewrites() {
  P x = any("x", floatValue);
  P square = oneOf({op("Pow", {x, scalar(2.0)}), op("Mul", {x, x})});
  P eps = constant("eps", [](const Tensor &t) { return t.numel() == 1 && isFloat(t.dtype()) && t.getDouble(0) >= 0; });
  P rms = op("Sqrt", {op("Add", {op("ReduceMean", {square}, "", meanOverLastAxis), eps})});
  P normed = oneOf({op("Mul", {x, op("Div", {scalar(1.0), rms})}), op("Mul", {x, op("Reciprocal", {rms})}),
                    op("Div", {x, rms})});
  P root = op("Mul", {normed, any("weight", [](const Value &v) { return rankIs(v, 1); })});
  return {{root, [](const Match &m) -> std::optional<Replacement> {
             return Replacement{"RMSNorm", {m.value("x"), m.value("weight")}, {{"epsilon", m.tensor("eps").getDouble(0)}}};
           }}};
}

// ---- fuse-layernorm ----

std::vector<Rewrite> layerNormRewrites() {
  P x = any("x", floatValue);
  P centred = op("Sub", {x, op("ReduceMean", {x}, "", meanOverLastAxis)});
  P square = oneOf({op("Pow", {centred, scalar(2.0)}), op("Mul", {centred, centred})});
  P eps = constant("eps", [](const Tensor &t) { return t.numel() == 1 && isFloat(t.dtype()) && t.getDouble(0) >= 0; });
  P normed = op("Div", {centred, op("Sqrt", {op("Add", {op("ReduceMean", {square}, "", meanOverLastAxis), eps})})});
  P w = any("weight", [](const Value &v) { return rankIs(v, 1); });
  P b = any("bias", [](const Value &v) { return rankIs(v, 1); });
  auto build = [](bool bias) {
    return [bias](const Match &m) -> std::optional<Replacement> {
      Replacement r{"LayerNormalization", {m.value("x"), m.value("weight")},
                    {{"axis", int64_t{-1}}, {"epsilon", m.tensor("eps").getDouble(0)}}};
      if (bias) r.inputs.push_back(m.value("bias"));
      return r;
    };
  };
  return {{op("Add", {op("Mul", {normed, w}), b}), build(true)}, {op("Mul", {normed, w}), build(false)}};
}

// ---- fuse-gelu ----

// x * p * 0.5 in the orders exporters write it.
P timesXHalf(const P &x, const P &p) {
  P half = scalar(0.5);
  return oneOf({op("Mul", {op("Mul", {x, p}), half}), op("Mul", {op("Mul", {x, half}), p}),
                op("Mul", {x, op("Mul", {p, half})})});
}

std::vector<Rewrite> geluRewrites() {
  P x = any("x", floatValue);
  P erfArg = oneOf({op("Div", {x, scalar(std::sqrt(2.0))}), op("Mul", {x, scalar(1 / std::sqrt(2.0))})});
  P erfForm = timesXHalf(x, op("Add", {op("Erf", {erfArg}), scalar(1.0)}));
  P cube = oneOf({op("Pow", {x, scalar(3.0)}), op("Mul", {x, op("Mul", {x, x})}), op("Mul", {op("Mul", {x, x}), x})});
  P inner = op("Add", {x, op("Mul", {cube, scalar(0.044715)})});
  P tanhForm = timesXHalf(x, op("Add", {op("Tanh", {op("Mul", {inner, scalar(std::sqrt(2.0 / M_PI))})}), scalar(1.0)}));
  return {{erfForm, replaceBy("GELU", {"x"}, {{"approximate", std::string("none")}})},
          {tanhForm, replaceBy("GELU", {"x"}, {{"approximate", std::string("tanh")}})}};
}

// ---- fuse-silu ----

std::vector<Rewrite> siluRewrites() {
  P x = any("x", floatValue);
  return {{op("Mul", {x, op("Sigmoid", {x})}), replaceBy("SiLU", {"x"})}};
}

// ---- fuse-swiglu ----

std::vector<Rewrite> swigluRewrites() {
  P x = any("x");
  P h = op("Mul", {op("SiLU", {op("Linear", {x, any("Wg")})}), op("Linear", {x, any("Wu")})});
  return {{op("Linear", {h, any("Wd")}), replaceBy("SwiGLU", {"x", "Wg", "Wu", "Wd"})}};
}

}  // namespace

std::unique_ptr<Pass> createFuseLinearPass() {
  return std::make_unique<FusePass>("fuse-linear", "Fuse MatMul by a constant [in, out] weight (+ bias) into Linear",
                                    linearRewrites(), std::vector<std::string>{},
                                    std::vector<std::string>{"linear-fused"});
}
std::unique_ptr<Pass> createFuseRMSNormPass() {
  return std::make_unique<FusePass>("fuse-rmsnorm", "Fuse x / sqrt(mean(x^2, -1) + eps) * weight into RMSNorm",
                                    rmsNormRewrites());
}
std::unique_ptr<Pass> createFuseLayerNormPass() {
  return std::make_unique<FusePass>("fuse-layernorm",
                                    "Fuse the decomposed layer norm over the last axis into LayerNormalization",
                                    layerNormRewrites());
}
std::unique_ptr<Pass> createFuseGELUPass() {
  return std::make_unique<FusePass>("fuse-gelu", "Fuse the erf and tanh forms of GELU into GELU", geluRewrites());
}
std::unique_ptr<Pass> createFuseSiLUPass() {
  return std::make_unique<FusePass>("fuse-silu", "Fuse x * Sigmoid(x) into SiLU", siluRewrites(),
                                    std::vector<std::string>{}, std::vector<std::string>{"silu-fused"});
}
std::unique_ptr<Pass> createFuseSwiGLUPass() {
  return std::make_unique<FusePass>("fuse-swiglu", "Fuse the LLaMA MLP (Linear, SiLU, Mul, Linear) into SwiGLU",
                                    swigluRewrites(), std::vector<std::string>{"linear-fused", "silu-fused"});
}

}  // namespace etac
