// etac's own fused ops (family Etac), made by the fusion passes from the ONNX
// op trees they replace (passes/lib/Fuse*.cpp):
//   Linear(x, W, b?)            x[..., K] @ W[K, N] (+ b[N])
//   RMSNorm(x, weight) {epsilon} x / sqrt(mean(x^2, -1) + epsilon) * weight[D]
//   GELU(x) {approximate}       x * Phi(x), "none" (erf) or "tanh"
//   SiLU(x)                     x * sigmoid(x)
//   SwiGLU(x, Wg, Wu, Wd)       Linear(SiLU(Linear(x, Wg)) * Linear(x, Wu), Wd)
// Weights are stored [in, out], as the ETA-VLA export does.
#include <string>
#include <vector>

#include "OpUtil.h"

namespace etac {

namespace {

using namespace ops;
using Dims = std::vector<Dim>;

void requireFloat(InferContext &c) {
  for (size_t i = 0; i < c.numInputs(); ++i)
    if (c.has(i) && !isFloat(c.in(i).dtype))
      c.error("operand " + std::to_string(i) + " must be floating-point, got " + c.in(i).str());
}

void requireRank(InferContext &c, size_t i, size_t rank, const char *what) {
  if (c.in(i).ranked && c.in(i).rank() != rank)
    c.error(std::string(what) + " must have rank " + std::to_string(rank) + ", got " + c.in(i).str());
}

// x[..., K] times a weight [K, N] (operand w): the dims [..., N].
Dims linearDims(InferContext &c, const Dims &x, size_t w, const char *what) {
  requireRank(c, w, 2, what);
  Dims out = x;
  if (!c.in(w).ranked) {
    out.back() = Dim::unknown();
    return out;
  }
  mergeDims(x.back(), c.in(w).dims[0], c, std::string("contracted dim of ") + what);
  out.back() = c.in(w).dims[1];
  return out;
}

void requireInput(InferContext &c) {
  requireSameDType(c);
  requireFloat(c);
  const TensorType &x = c.in(0);
  if (x.ranked && x.rank() == 0) c.error("operand 0 must not be a scalar");
}

void inferLinear(InferContext &c) {
  requireInput(c);
  const TensorType &x = c.in(0);
  if (!x.ranked) {
    requireRank(c, 1, 2, "weight");
    return c.results.push_back(TensorType::unranked(x.dtype));
  }
  Dims dims = linearDims(c, x.dims, 1, "weight");
  if (c.has(2)) {
    requireRank(c, 2, 1, "bias");
    if (c.in(2).ranked) dims.back() = mergeDims(dims.back(), c.in(2).dims[0], c, "bias size");
  }
  c.results.push_back(TensorType(x.dtype, dims));
}

void inferRMSNorm(InferContext &c) {
  requireInput(c);
  requireRank(c, 1, 1, "weight");
  if (c.op.getFloat("epsilon", 0.0) < 0) c.error("epsilon must not be negative");
  TensorType x = c.in(0);
  if (x.ranked && c.in(1).ranked) x.dims.back() = mergeDims(x.dims.back(), c.in(1).dims[0], c, "weight size");
  c.results.push_back(x);
}

void inferGELU(InferContext &c) {
  requireFloat(c);
  std::string a = c.op.getString("approximate", "none");
  if (a != "none" && a != "tanh") c.error("approximate must be \"none\" or \"tanh\", got \"" + a + "\"");
  c.results.push_back(c.in(0));
}

void inferSiLU(InferContext &c) {
  requireFloat(c);
  c.results.push_back(c.in(0));
}

void inferSwiGLU(InferContext &c) {
  requireInput(c);
  const TensorType &x = c.in(0);
  if (!x.ranked) {
    for (size_t i = 1; i < 4; ++i) requireRank(c, i, 2, "weight");
    return c.results.push_back(TensorType::unranked(x.dtype));
  }
  Dims gate = linearDims(c, x.dims, 1, "gate weight");
  Dims up = linearDims(c, x.dims, 2, "up weight");
  gate.back() = mergeDims(gate.back(), up.back(), c, "hidden size of gate and up weights");
  c.results.push_back(TensorType(x.dtype, linearDims(c, gate, 3, "down weight")));
}

}  // namespace

void registerEtacOps(OpRegistry &r) {
  r.add({"Linear", 2, 3, 1, 1, {}, inferLinear, "x[..., K] @ W[K, N] (+ b[N]): a linear layer, weights [in, out]"});
  r.add({"RMSNorm",
         2,
         2,
         1,
         1,
         {{"epsilon", AttrKind::Float, true}},
         inferRMSNorm,
         "x / sqrt(mean(x^2 over the last axis) + epsilon) * weight"});
  r.add({"GELU",
         1,
         1,
         1,
         1,
         {{"approximate", AttrKind::String}},
         inferGELU,
         "x * Phi(x), exact (erf, approximate \"none\") or by tanh (\"tanh\")"});
  r.add({"SiLU", 1, 1, 1, 1, {}, inferSiLU, "x * sigmoid(x)"});
  r.add({"SwiGLU",
         4,
         4,
         1,
         1,
         {},
         inferSwiGLU,
         "the LLaMA MLP: Linear(SiLU(Linear(x, Wgate)) * Linear(x, Wup), Wdown), no biases"});
}

}  // namespace etac
