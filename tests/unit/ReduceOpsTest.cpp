// Reduce ops: symbolic type functions (kept dims stay symbolic, non-constant
// axes, rejected axes) and kernels on hand-computed values.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "OpTestUtil.h"

using namespace etac;
using namespace etac::test;

TEST(ReduceTypes, KeptDimsStaySymbolic) {
  Dim b = sym("b"), n = sym("n");
  TensorType x = f32({b, n + Dim(1), 768});
  EXPECT_EQ(infer("ReduceMean", {x}, {{"axes", Ints{-1}}}), "f32[b,n+1,1]");
  EXPECT_EQ(infer("ReduceMax", {x}, {{"axes", Ints{1}}, {"keepdims", int64_t{0}}}), "f32[b,768]");
  EXPECT_EQ(infer("ReduceL2", {x}), "f32[1,1,1]");  // no axes: all of them
  EXPECT_EQ(infer("ReduceSum", {x, i64s({0, 2})}), "f32[1,n+1,1]");
  EXPECT_EQ(infer("ReduceSum", {x, i64s({})}, {{"keepdims", int64_t{0}}}), "f32[]");
  EXPECT_EQ(infer("ReduceSum", {x, i64s({})}, {{"noop_with_empty_axes", int64_t{1}}}), "f32[b,n+1,768]");
  EXPECT_EQ(infer("ArgMax", {x}, {{"axis", int64_t{1}}, {"keepdims", int64_t{0}}}), "i64[b,768]");
  EXPECT_EQ(infer("CumSum", {x, Tensor::scalar(DType::I32, -1)}), "f32[b,n+1,768]");
}

TEST(ReduceTypes, UnknownAxesAndRanks) {
  TensorType x = f32({sym("b"), 1, sym("n"), 4});
  TensorType axes2(DType::I64, {2});
  EXPECT_EQ(infer("ReduceSum", {x, axes2}), "f32[?,1,?,?]");  // size-1 dims stay 1
  EXPECT_EQ(infer("ReduceSum", {x, axes2}, {{"keepdims", int64_t{0}}}), "f32[?,?]");
  EXPECT_EQ(infer("ReduceSum", {x, TensorType(DType::I64, {Dim()})}, {{"keepdims", int64_t{0}}}), "f32[*]");
  // Reducing everything without keepdims gives a scalar even when unranked.
  EXPECT_EQ(infer("ReduceProd", {TensorType::unranked(DType::F32)}, {{"keepdims", int64_t{0}}}), "f32[]");
  EXPECT_EQ(infer("ReduceProd", {TensorType::unranked(DType::F32)}, {{"axes", Ints{1}}}), "f32[*]");
}

TEST(ReduceTypes, RejectsInvalidAxes) {
  TensorType x = f32({sym("n"), 4});
  EXPECT_NE(rejection("ReduceMean", {x}, {{"axes", Ints{2}}}).find("out of range"), std::string::npos);
  EXPECT_NE(rejection("ReduceMean", {x}, {{"axes", Ints{1, -1}}}).find("repeated"), std::string::npos);
  EXPECT_NE(rejection("ReduceSum", {x, i64s({-3})}).find("out of range"), std::string::npos);
  EXPECT_NE(rejection("ArgMin", {x}, {{"axis", int64_t{-3}}}).find("out of range"), std::string::npos);
  EXPECT_NE(rejection("CumSum", {x, Tensor::scalar(DType::I64, 2)}).find("out of range"), std::string::npos);
  EXPECT_NE(rejection("CumSum", {x, Tensor::scalar(DType::F32, 0)}).find("axis must be"), std::string::npos);
  EXPECT_NE(rejection("ReduceMax", {TensorType(DType::Bool, {4})}).find("numeric"), std::string::npos);
}

TEST(ReduceKernels, SumsOverSelectedAxes) {
  // x[i][j][k] = 4i + 2j + k
  Tensor x = Tensor::fromVector<float>(DType::F32, {2, 2, 2}, {0, 1, 2, 3, 4, 5, 6, 7});
  Tensor axes = i64s({0, 2});
  Tensor s = runOne("ReduceSum", {&x, &axes});
  EXPECT_EQ(s.shape(), (Ints{1, 2, 1}));
  EXPECT_EQ(values<float>(s), (std::vector<float>{0 + 1 + 4 + 5, 2 + 3 + 6 + 7}));
  Tensor all = runOne("ReduceSumSquare", {&x}, {{"keepdims", int64_t{0}}});
  EXPECT_EQ(all.rank(), 0u);
  EXPECT_EQ(all.data<float>()[0], 140.0f);  // 0+1+4+...+49
  Tensor mean = runOne("ReduceMean", {&x}, {{"axes", Ints{1}}});
  EXPECT_EQ(values<float>(mean), (std::vector<float>{1, 2, 5, 6}));
}

TEST(ReduceKernels, NormsExtremaAndIntegers) {
  Tensor v = Tensor::fromVector<float>(DType::F32, {2, 2}, {3, -4, 1e3f, 1e3f});
  std::vector<float> l2 = values<float>(runOne("ReduceL2", {&v}, {{"axes", Ints{1}}}));
  EXPECT_EQ(l2[0], 5.0f);
  EXPECT_FLOAT_EQ(l2[1], 1e3f * std::sqrt(2.0f));
  EXPECT_EQ(values<float>(runOne("ReduceL1", {&v}, {{"axes", Ints{1}}}))[0], 7.0f);
  // log(e^1000 + e^1000) does not overflow.
  EXPECT_FLOAT_EQ(values<float>(runOne("ReduceLogSumExp", {&v}, {{"axes", Ints{1}}}))[1],
                  1000.0f + std::log(2.0f));
  EXPECT_EQ(values<float>(runOne("ReduceMin", {&v}, {{"axes", Ints{0}}})), (std::vector<float>{3, -4}));

  float nan = std::numeric_limits<float>::quiet_NaN();
  Tensor withNaN = Tensor::fromVector<float>(DType::F32, {3}, {1, nan, 2});
  EXPECT_TRUE(std::isnan(runOne("ReduceMax", {&withNaN}).data<float>()[0]));

  Tensor ints = Tensor::fromVector<int32_t>(DType::I32, {4}, {-3, 2, 5, 3});
  EXPECT_EQ(runOne("ReduceProd", {&ints}).data<int32_t>()[0], -90);
  EXPECT_EQ(runOne("ReduceMean", {&ints}).data<int32_t>()[0], 1);  // 7/4 truncated
}

TEST(ReduceKernels, ArgExtremaAndCumSum) {
  Tensor x = Tensor::fromVector<float>(DType::F32, {2, 3}, {1, 5, 5, 7, 0, 7});
  EXPECT_EQ(values<int64_t>(runOne("ArgMax", {&x}, {{"axis", int64_t{1}}})), (Ints{1, 0}));
  EXPECT_EQ(
      values<int64_t>(runOne("ArgMax", {&x}, {{"axis", int64_t{1}}, {"select_last_index", int64_t{1}}})),
      (Ints{2, 2}));
  Tensor argmin = runOne("ArgMin", {&x}, {{"axis", int64_t{0}}, {"keepdims", int64_t{0}}});
  EXPECT_EQ(argmin.shape(), (Ints{3}));
  EXPECT_EQ(values<int64_t>(argmin), (Ints{0, 1, 0}));

  Tensor axis = Tensor::scalar(DType::I64, 1);
  EXPECT_EQ(values<float>(runOne("CumSum", {&x, &axis})), (std::vector<float>{1, 6, 11, 7, 7, 14}));
  EXPECT_EQ(
      values<float>(runOne("CumSum", {&x, &axis}, {{"exclusive", int64_t{1}}, {"reverse", int64_t{1}}})),
      (std::vector<float>{10, 5, 0, 7, 7, 0}));
}
