// etac's fused ops (family Etac): symbolic type functions and kernels,
// checked against the same computation composed of ONNX-op kernels (an
// independent path through evaluateOp) and against values by hand.
#include <gtest/gtest.h>

#include <cmath>

#include "OpTestUtil.h"

using namespace etac;
using namespace etac::test;

namespace {

TEST(EtacOps, TypeFunctions) {
  Dim n = Dim::symbol("n");
  EXPECT_EQ(infer("Linear", {f32({1, n, 4}), f32({4, 6}), f32({6})}), "f32[1,n,6]");
  EXPECT_EQ(infer("Linear", {f32({n, 4}), f32({4, 6})}), "f32[n,6]");
  EXPECT_NE(rejection("Linear", {f32({n, 4}), f32({5, 6})}).find("contracted dim"), std::string::npos);
  EXPECT_NE(rejection("Linear", {f32({n, 4}), f32({4, 6}), f32({5})}).find("bias size"), std::string::npos);
  EXPECT_EQ(infer("RMSNorm", {f32({2, n, 8}), f32({8})}, {{"epsilon", 1e-6}}), "f32[2,n,8]");
  EXPECT_NE(rejection("RMSNorm", {f32({2, 8}), f32({8})}).find("epsilon"), std::string::npos);
  EXPECT_NE(rejection("RMSNorm", {f32({2, 8}), f32({4})}, {{"epsilon", 1e-6}}).find("weight size"),
            std::string::npos);
  EXPECT_EQ(infer("GELU", {f32({n, 3})}, {{"approximate", std::string("tanh")}}), "f32[n,3]");
  EXPECT_NE(rejection("GELU", {f32({3})}, {{"approximate", std::string("fast")}}).find("approximate"),
            std::string::npos);
  EXPECT_EQ(infer("SiLU", {f32({n})}), "f32[n]");
  EXPECT_EQ(infer("SwiGLU", {f32({1, n, 4}), f32({4, 6}), f32({4, 6}), f32({6, 4})}), "f32[1,n,4]");
  EXPECT_NE(rejection("SwiGLU", {f32({1, n, 4}), f32({4, 6}), f32({4, 5}), f32({6, 4})}).find("hidden size"),
            std::string::npos);
}

TEST(EtacOps, LinearByHand) {
  // [[1,2]] @ [[1,0,2],[0,1,3]] + [10,20,30] = [[11,22,38]]
  Tensor x = f32s({1, 2}, {1, 2}), w = f32s({2, 3}, {1, 0, 2, 0, 1, 3}), b = f32s({3}, {10, 20, 30});
  Tensor y = runOne("Linear", {&x, &w, &b});
  expectClose(y, f32s({1, 3}, {11, 22, 38}), 0);
}

TEST(EtacOps, LinearMatchesMatMulAdd) {
  Tensor x = randn({2, 5, 4}, 1), w = randn({4, 3}, 2), b = randn({3}, 3);
  Tensor xw = runOne("MatMul", {&x, &w});
  expectClose(runOne("Linear", {&x, &w, &b}), runOne("Add", {&xw, &b}));
  expectClose(runOne("Linear", {&x, &w}), xw);
}

TEST(EtacOps, RMSNormByHandAndComposed) {
  // x = [3, 4]: mean(x^2) = 12.5, eps 0: x / sqrt(12.5) * [1, 2]
  double r = std::sqrt(12.5);
  Tensor x1 = f32s({1, 2}, {3, 4}), w1 = f32s({2}, {1, 2});
  expectClose(runOne("RMSNorm", {&x1, &w1}, {{"epsilon", 0.0}}), f32s({1, 2}, {float(3 / r), float(8 / r)}));
  Tensor x = randn({2, 3, 8}, 4), w = randn({8}, 5);
  Tensor two = scalar(2), eps = scalar(1e-6);
  Tensor sq = runOne("Pow", {&x, &two});
  Tensor ms = runOne("ReduceMean", {&sq}, {{"axes", std::vector<int64_t>{-1}}});
  Tensor msEps = runOne("Add", {&ms, &eps});
  Tensor rms = runOne("Sqrt", {&msEps});
  Tensor normed = runOne("Div", {&x, &rms});
  Tensor ref = runOne("Mul", {&normed, &w});
  expectClose(runOne("RMSNorm", {&x, &w}, {{"epsilon", 1e-6}}), ref);
}

TEST(EtacOps, GELUComposed) {
  Tensor x = randn({4, 16}, 6);
  Tensor one = scalar(1), half = scalar(0.5), three = scalar(3), sqrt2 = scalar(std::sqrt(2.0));
  Tensor c = scalar(0.044715), sqrt2OverPi = scalar(std::sqrt(2 / M_PI));
  Tensor xOverSqrt2 = runOne("Div", {&x, &sqrt2});
  Tensor erf = runOne("Erf", {&xOverSqrt2});
  Tensor erfPlus1 = runOne("Add", {&erf, &one});
  Tensor xErf = runOne("Mul", {&x, &erfPlus1});
  Tensor erfForm = runOne("Mul", {&xErf, &half});
  expectClose(runOne("GELU", {&x}, {{"approximate", std::string("none")}}), erfForm);
  expectClose(runOne("GELU", {&x}), erfForm);  // "none" is the default
  Tensor cube = runOne("Pow", {&x, &three});
  Tensor cubeC = runOne("Mul", {&cube, &c});
  Tensor inner = runOne("Add", {&x, &cubeC});
  Tensor scaled = runOne("Mul", {&inner, &sqrt2OverPi});
  Tensor t = runOne("Tanh", {&scaled});
  Tensor halfX = runOne("Mul", {&x, &half});
  Tensor tPlus1 = runOne("Add", {&t, &one});
  Tensor tanhForm = runOne("Mul", {&halfX, &tPlus1});
  expectClose(runOne("GELU", {&x}, {{"approximate", std::string("tanh")}}), tanhForm);
  // By hand: GELU(0) = 0, GELU(1) = Phi(1) = 0.8413447.
  Tensor x01 = f32s({2}, {0, 1});
  expectClose(runOne("GELU", {&x01}), f32s({2}, {0, 0.8413447f}));
}

TEST(EtacOps, SiLUAndSwiGLUComposed) {
  Tensor x = randn({2, 3, 4}, 7);
  Tensor sigX = runOne("Sigmoid", {&x});
  Tensor silu = runOne("Mul", {&x, &sigX});
  expectClose(runOne("SiLU", {&x}), silu);
  Tensor zero = f32s({1}, {0});
  expectClose(runOne("SiLU", {&zero}), f32s({1}, {0}), 0);
  Tensor wg = randn({4, 6}, 8), wu = randn({4, 6}, 9), wd = randn({6, 4}, 10);
  Tensor g = runOne("MatMul", {&x, &wg});
  Tensor sigG = runOne("Sigmoid", {&g});
  Tensor siluG = runOne("Mul", {&g, &sigG});
  Tensor up = runOne("MatMul", {&x, &wu});
  Tensor h = runOne("Mul", {&siluG, &up});
  expectClose(runOne("SwiGLU", {&x, &wg, &wu, &wd}), runOne("MatMul", {&h, &wd}));
}

}  // namespace
