// etac's fused ops (family Etac): symbolic type functions and kernels,
// checked against the same computation composed of ONNX-op kernels (an
// independent path through evaluateOp) and against values by hand.
#include <gtest/gtest.h>

#include <cmath>

#include "etac/eval/Evaluator.h"
#include "etac/ir/Error.h"
#include "etac/ir/OpRegistry.h"

using namespace etac;

namespace {

using Ints = std::vector<int64_t>;
using Floats = std::vector<float>;

Tensor f32s(Ints shape, Floats v) { return Tensor::fromVector<float>(DType::F32, shape, v); }
Tensor scalar(double v) { return Tensor::scalar(DType::F32, v); }

// One op on concrete operands, through the evaluator.
Tensor run(const std::string &kind, const std::vector<Tensor> &ins, std::map<std::string, Attribute> attrs = {}) {
  Graph g;
  std::vector<Value *> vs;
  std::vector<const Tensor *> args;
  for (const Tensor &t : ins) {
    vs.push_back(g.addInput("x" + std::to_string(vs.size()), t.type()));
    args.push_back(&t);
  }
  Op *op = g.addOp(kind, vs, std::move(attrs), {{"r", TensorType::unranked(DType::F32)}});
  return evaluateOp(*op, args).at(0);
}

std::string inferType(const std::string &kind, const std::vector<TensorType> &ins,
                      std::map<std::string, Attribute> attrs = {}) {
  Graph g;
  std::vector<Value *> vs;
  for (const TensorType &t : ins) vs.push_back(g.addInput("x" + std::to_string(vs.size()), t));
  Op *op = g.addOp(kind, vs, std::move(attrs), {{"r", TensorType::unranked(DType::F32)}});
  try {
    return inferOpTypes(*op).at(0).str();
  } catch (const Error &e) {
    return e.what();
  }
}

TensorType f32(std::vector<Dim> d) { return TensorType(DType::F32, std::move(d)); }

Tensor randn(Ints shape, uint64_t seed) {
  Graph g;
  g.addInput("x", TensorType(DType::F32, std::vector<Dim>(shape.begin(), shape.end())));
  return randomInputs(g, {}, seed).at("x");
}

void expectNear(const Tensor &a, const Tensor &b, double tol = 1e-5) {
  ASSERT_EQ(a.shape(), b.shape());
  EXPECT_LE(relativeError(a, b), tol);
}

TEST(EtacOps, TypeFunctions) {
  Dim n = Dim::symbol("n");
  EXPECT_EQ(inferType("Linear", {f32({1, n, 4}), f32({4, 6}), f32({6})}), "f32[1,n,6]");
  EXPECT_EQ(inferType("Linear", {f32({n, 4}), f32({4, 6})}), "f32[n,6]");
  EXPECT_NE(inferType("Linear", {f32({n, 4}), f32({5, 6})}).find("contracted dim"), std::string::npos);
  EXPECT_NE(inferType("Linear", {f32({n, 4}), f32({4, 6}), f32({5})}).find("bias size"), std::string::npos);
  EXPECT_EQ(inferType("RMSNorm", {f32({2, n, 8}), f32({8})}, {{"epsilon", 1e-6}}), "f32[2,n,8]");
  EXPECT_NE(inferType("RMSNorm", {f32({2, 8}), f32({8})}).find("epsilon"), std::string::npos);
  EXPECT_NE(inferType("RMSNorm", {f32({2, 8}), f32({4})}, {{"epsilon", 1e-6}}).find("weight size"), std::string::npos);
  EXPECT_EQ(inferType("GELU", {f32({n, 3})}, {{"approximate", std::string("tanh")}}), "f32[n,3]");
  EXPECT_NE(inferType("GELU", {f32({3})}, {{"approximate", std::string("fast")}}).find("approximate"),
            std::string::npos);
  EXPECT_EQ(inferType("SiLU", {f32({n})}), "f32[n]");
  EXPECT_EQ(inferType("SwiGLU", {f32({1, n, 4}), f32({4, 6}), f32({4, 6}), f32({6, 4})}), "f32[1,n,4]");
  EXPECT_NE(inferType("SwiGLU", {f32({1, n, 4}), f32({4, 6}), f32({4, 5}), f32({6, 4})}).find("hidden size"),
            std::string::npos);
}

TEST(EtacOps, LinearByHand) {
  // [[1,2]] @ [[1,0,2],[0,1,3]] + [10,20,30] = [[11,22,38]]
  Tensor y = run("Linear", {f32s({1, 2}, {1, 2}), f32s({2, 3}, {1, 0, 2, 0, 1, 3}), f32s({3}, {10, 20, 30})});
  expectNear(y, f32s({1, 3}, {11, 22, 38}), 0);
}

TEST(EtacOps, LinearMatchesMatMulAdd) {
  Tensor x = randn({2, 5, 4}, 1), w = randn({4, 3}, 2), b = randn({3}, 3);
  expectNear(run("Linear", {x, w, b}), run("Add", {run("MatMul", {x, w}), b}));
  expectNear(run("Linear", {x, w}), run("MatMul", {x, w}));
}

TEST(EtacOps, RMSNormByHandAndComposed) {
  // x = [3, 4]: mean(x^2) = 12.5, eps 0: x / sqrt(12.5) * [1, 2]
  double r = std::sqrt(12.5);
  expectNear(run("RMSNorm", {f32s({1, 2}, {3, 4}), f32s({2}, {1, 2})}, {{"epsilon", 0.0}}),
             f32s({1, 2}, {float(3 / r), float(8 / r)}));
  Tensor x = randn({2, 3, 8}, 4), w = randn({8}, 5);
  Tensor ms = run("ReduceMean", {run("Pow", {x, scalar(2)})}, {{"axes", std::vector<int64_t>{-1}}});
  Tensor ref = run("Mul", {run("Div", {x, run("Sqrt", {run("Add", {ms, scalar(1e-6)})})}), w});
  expectNear(run("RMSNorm", {x, w}, {{"epsilon", 1e-6}}), ref);
}

TEST(EtacOps, GELUComposed) {
  Tensor x = randn({4, 16}, 6);
  Tensor erfForm =
      run("Mul", {run("Mul", {x, run("Add", {run("Erf", {run("Div", {x, scalar(std::sqrt(2.0))})}), scalar(1)})}),
                  scalar(0.5)});
  expectNear(run("GELU", {x}, {{"approximate", std::string("none")}}), erfForm);
  expectNear(run("GELU", {x}), erfForm);  // "none" is the default
  Tensor inner = run("Add", {x, run("Mul", {run("Pow", {x, scalar(3)}), scalar(0.044715)})});
  Tensor t = run("Tanh", {run("Mul", {inner, scalar(std::sqrt(2 / M_PI))})});
  Tensor tanhForm = run("Mul", {run("Mul", {x, scalar(0.5)}), run("Add", {t, scalar(1)})});
  expectNear(run("GELU", {x}, {{"approximate", std::string("tanh")}}), tanhForm);
  // By hand: GELU(0) = 0, GELU(1) = Phi(1) = 0.8413447.
  expectNear(run("GELU", {f32s({2}, {0, 1})}), f32s({2}, {0, 0.8413447f}));
}

TEST(EtacOps, SiLUAndSwiGLUComposed) {
  Tensor x = randn({2, 3, 4}, 7);
  Tensor silu = run("Mul", {x, run("Sigmoid", {x})});
  expectNear(run("SiLU", {x}), silu);
  expectNear(run("SiLU", {f32s({1}, {0})}), f32s({1}, {0}), 0);
  Tensor wg = randn({4, 6}, 8), wu = randn({4, 6}, 9), wd = randn({6, 4}, 10);
  Tensor g = run("MatMul", {x, wg});
  Tensor h = run("Mul", {run("Mul", {g, run("Sigmoid", {g})}), run("MatMul", {x, wu})});
  expectNear(run("SwiGLU", {x, wg, wu, wd}), run("MatMul", {h, wd}));
}

}  // namespace
