// Elementwise ops: symbolic type functions (broadcasting of symbolic dims,
// dtype rules, rejected ops) and kernels on hand-computed values.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "OpTestUtil.h"

using namespace etac;
using namespace etac::test;

TEST(ElementwiseTypes, BroadcastsSymbolicDims) {
  Dim n = sym("n"), b = sym("b");
  EXPECT_EQ(infer("Add", {f32({1, n, 768}), f32({768})}), "f32[1,n,768]");
  EXPECT_EQ(infer("Mul", {f32({b, n, 1}), f32({1, n, 4})}), "f32[b,n,4]");
  EXPECT_EQ(infer("Sub", {f32({n + Dim(96)}), f32({n + Dim(96)})}), "f32[n+96]");
  // Different symbols: equal (or one is 1) at run time, unknown here.
  EXPECT_EQ(infer("Div", {f32({n}), f32({b})}), "f32[?]");
  EXPECT_EQ(infer("Add", {f32({n, 4}), TensorType::unranked(DType::F32)}), "f32[*]");
  EXPECT_EQ(infer("Max", {f32({n, 1}), f32({1, 3}), f32({})}), "f32[n,3]");
  EXPECT_NE(rejection("Add", {f32({3}), f32({4})}).find("broadcast"), std::string::npos);
}

TEST(ElementwiseTypes, ResultElementTypes) {
  Dim n = sym("n");
  TensorType i64n(DType::I64, {n});
  EXPECT_EQ(infer("Less", {f32({n, 1}), f32({4})}), "bool[n,4]");
  EXPECT_EQ(infer("IsNaN", {f32({n})}), "bool[n]");
  EXPECT_EQ(infer("Where", {TensorType(DType::Bool, {n, 1}), i64n, TensorType(DType::I64, {})}), "i64[n,n]");
  EXPECT_EQ(infer("Pow", {i64n, f32({1})}), "i64[n]");  // the base's type
  EXPECT_EQ(infer("Cast", {f32({n, 2})}, {{"to", DType::F16}}), "f16[n,2]");
  EXPECT_EQ(infer("CastLike", {f32({n}), i64n}), "i64[n]");
  EXPECT_EQ(infer("Clip", {f32({n}), TensorType(DType::F32, {}), std::nullopt}), "f32[n]");
  EXPECT_EQ(infer("PRelu", {f32({n, 3}), f32({3})}), "f32[n,3]");
  auto dropout = inferAll("Dropout", {f32({n})}, {}, 2);
  EXPECT_EQ(dropout[0].str(), "f32[n]");
  EXPECT_EQ(dropout[1].str(), "bool[n]");
}

TEST(ElementwiseTypes, RejectsInvalidOps) {
  Dim n = sym("n");
  TensorType i32n(DType::I32, {n});
  EXPECT_NE(rejection("Add", {f32({n}), i32n}).find("same element type"), std::string::npos);
  EXPECT_NE(rejection("Exp", {i32n}).find("floating-point"), std::string::npos);
  EXPECT_NE(rejection("And", {f32({n}), f32({n})}).find("bool"), std::string::npos);
  EXPECT_NE(rejection("Mod", {f32({n}), f32({n})}).find("fmod=1"), std::string::npos);
  EXPECT_EQ(rejection("Mod", {f32({n}), f32({n})}, {{"fmod", int64_t{1}}}), "(accepted)");
  EXPECT_NE(rejection("BitShift", {TensorType(DType::U8, {n}), TensorType(DType::U8, {})},
                      {{"direction", std::string("UP")}})
                .find("LEFT or RIGHT"),
            std::string::npos);
  EXPECT_NE(rejection("BitShift", {i32n, i32n}, {{"direction", std::string("LEFT")}}).find("unsigned"),
            std::string::npos);
  EXPECT_NE(rejection("PRelu", {f32({n, 3}), f32({4})}).find("slope"), std::string::npos);
  EXPECT_NE(rejection("PRelu", {f32({n, 1}), f32({3})}).find("slope"), std::string::npos);
  EXPECT_NE(rejection("Clip", {f32({n}), f32({2})}).find("min must be a scalar"), std::string::npos);
  EXPECT_NE(rejection("Where", {f32({n}), f32({n}), f32({n})}).find("bool"), std::string::npos);
}

TEST(ElementwiseTypes, DropoutRejectsConstantTrainingMode) {
  Graph g;
  Value *x = g.addInput("x", f32({sym("n")}));
  auto constant = [&](Tensor t) {
    return g.addOp("Constant", {}, {{"value", t}}, {{"c", t.type()}})->output();
  };
  Value *ratio = constant(Tensor::scalar(DType::F32, 0.1));
  Value *training = constant(Tensor::scalar(DType::Bool, 1));
  Op *op = g.addOp("Dropout", {x, ratio, training}, {}, {{"y", x->type}});
  EXPECT_THROW(inferOpTypes(*op), Error);
  // Training with ratio 0 is still the identity.
  op->inputs[1] = constant(Tensor::scalar(DType::F32, 0.0));
  EXPECT_EQ(inferOpTypes(*op).at(0).str(), "f32[n]");
}

TEST(ElementwiseKernels, BroadcastingArithmetic) {
  Tensor a = tensor<float>(DType::F32, {2, 3}, {1, 2, 3, 4, 5, 6});
  Tensor row = tensor<float>(DType::F32, {3}, {10, 20, 30});
  Tensor col = tensor<float>(DType::F32, {2, 1}, {100, 200});
  Tensor sum = run("Add", {&a, &row}).at(0);
  EXPECT_EQ(sum.shape(), (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(values<float>(sum), (std::vector<float>{11, 22, 33, 14, 25, 36}));
  Tensor outer = run("Sub", {&col, &row}).at(0);
  EXPECT_EQ(values<float>(outer), (std::vector<float>{90, 80, 70, 190, 180, 170}));
  Tensor mean = run("Mean", {&a, &row, &col}).at(0);
  EXPECT_FLOAT_EQ(mean.data<float>()[5], (6 + 30 + 200) / 3.0f);
}

TEST(ElementwiseKernels, IntegerDivisionAndModulo) {
  Tensor a = tensor<int32_t>(DType::I32, {4}, {7, -7, 7, -7});
  Tensor b2 = tensor<int32_t>(DType::I32, {4}, {2, 2, -2, -2});
  Tensor b3 = tensor<int32_t>(DType::I32, {4}, {3, 3, -3, -3});
  EXPECT_EQ(values<int32_t>(run("Div", {&a, &b2}).at(0)), (std::vector<int32_t>{3, -3, -3, 3}));
  EXPECT_EQ(values<int32_t>(run("Mod", {&a, &b3}).at(0)), (std::vector<int32_t>{1, 2, -2, -1}));
  EXPECT_EQ(values<int32_t>(run("Mod", {&a, &b3}, {{"fmod", int64_t{1}}}).at(0)),
            (std::vector<int32_t>{1, -1, 1, -1}));
  Tensor zero = tensor<int32_t>(DType::I32, {1}, {0});
  EXPECT_THROW(run("Div", {&a, &zero}), Error);
  // Integer overflow wraps.
  Tensor big = tensor<int32_t>(DType::I32, {1}, {std::numeric_limits<int32_t>::max()});
  Tensor one = tensor<int32_t>(DType::I32, {1}, {1});
  EXPECT_EQ(run("Add", {&big, &one}).at(0).data<int32_t>()[0], std::numeric_limits<int32_t>::min());
}

TEST(ElementwiseKernels, PowMixedTypes) {
  Tensor base = tensor<int64_t>(DType::I64, {3}, {3, 2, -2});
  Tensor intExp = tensor<int64_t>(DType::I64, {3}, {4, -1, 3});
  EXPECT_EQ(values<int64_t>(run("Pow", {&base, &intExp}).at(0)), (std::vector<int64_t>{81, 0, -8}));
  Tensor half = tensor<float>(DType::F32, {1}, {0.5f});
  Tensor r = run("Pow", {&base, &half}).at(0);  // sqrt(3), sqrt(2) truncated; sqrt(-2) is NaN -> 0
  EXPECT_EQ(r.dtype(), DType::I64);
  EXPECT_EQ(values<int64_t>(r), (std::vector<int64_t>{1, 1, 0}));
  Tensor x = tensor<float>(DType::F32, {2}, {2.0f, 9.0f});
  Tensor e = tensor<int32_t>(DType::I32, {2}, {10, -1});
  std::vector<float> p = values<float>(run("Pow", {&x, &e}).at(0));
  EXPECT_EQ(p[0], 1024.0f);
  EXPECT_FLOAT_EQ(p[1], 1.0f / 9.0f);
}

TEST(ElementwiseKernels, RoundingAndSelection) {
  Tensor x = tensor<float>(DType::F32, {6}, {0.5f, 1.5f, 2.5f, -0.5f, -2.5f, 2.4f});
  EXPECT_EQ(values<float>(run("Round", {&x}).at(0)), (std::vector<float>{0, 2, 2, -0.0f, -2, 2}));
  Tensor hi = Tensor::scalar(DType::F32, 1.0);
  EXPECT_EQ(values<float>(run("Clip", {&x, nullptr, &hi}).at(0)),
            (std::vector<float>{0.5f, 1, 1, -0.5f, -2.5f, 1}));

  float nan = std::numeric_limits<float>::quiet_NaN();
  Tensor p = tensor<float>(DType::F32, {3}, {1, nan, 5});
  Tensor q = tensor<float>(DType::F32, {3}, {nan, 2, 3});
  std::vector<float> m = values<float>(run("Max", {&p, &q}).at(0));
  EXPECT_TRUE(std::isnan(m[0]) && std::isnan(m[1]));
  EXPECT_EQ(m[2], 5);

  Tensor cond = tensor<uint8_t>(DType::Bool, {2, 1}, {1, 0});  // bools are bytes
  Tensor a = tensor<int64_t>(DType::I64, {2}, {1, 2});
  Tensor b = Tensor::scalar(DType::I64, -1);
  EXPECT_EQ(values<int64_t>(run("Where", {&cond, &a, &b}).at(0)), (std::vector<int64_t>{1, 2, -1, -1}));
}

TEST(ElementwiseKernels, CastsAndShifts) {
  Tensor x = tensor<float>(DType::F32, {4}, {-1.7f, 2.9f, 0.0f, 0.25f});
  EXPECT_EQ(values<int32_t>(run("Cast", {&x}, {{"to", DType::I32}}).at(0)),
            (std::vector<int32_t>{-1, 2, 0, 0}));
  EXPECT_EQ(values<bool>(run("Cast", {&x}, {{"to", DType::Bool}}).at(0)),
            (std::vector<bool>{true, true, false, true}));
  Tensor h = run("Cast", {&x}, {{"to", DType::F16}}).at(0);
  EXPECT_EQ(h.data<uint16_t>()[3], 0x3400);  // 0.25 in IEEE half
  Tensor v = tensor<uint32_t>(DType::U32, {3}, {1, 1, 0x80000000u});
  Tensor n = tensor<uint32_t>(DType::U32, {3}, {4, 33, 31});
  EXPECT_EQ(values<uint32_t>(run("BitShift", {&v, &n}, {{"direction", std::string("LEFT")}}).at(0)),
            (std::vector<uint32_t>{16, 0, 0}));
  EXPECT_EQ(values<uint32_t>(run("BitShift", {&v, &n}, {{"direction", std::string("RIGHT")}}).at(0)),
            (std::vector<uint32_t>{0, 0, 1}));
}
