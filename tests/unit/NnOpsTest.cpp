// Neural-network ops: symbolic type functions (batch broadcasting in MatMul,
// convolution and pooling geometry, normalization statistics, Einsum
// equations; rejected ops) and kernels on hand-computed values.
#include <gtest/gtest.h>

#include <cmath>

#include "OpTestUtil.h"

using namespace etac;
using namespace etac::test;

namespace {

const Dim L = Dim::symbol("text_len"), B = Dim::symbol("b");

}  // namespace

// ---- symbolic type functions ----

TEST(NnTypes, MatMulBroadcastsSymbolicBatches) {
  EXPECT_EQ(infer("MatMul", {f32({B, 12, L, 64}), f32({B, 12, 64, L})}), "f32[b,12,text_len,text_len]");
  EXPECT_EQ(infer("MatMul", {f32({B, L, 768}), f32({768, 3072})}), "f32[b,text_len,3072]");
  EXPECT_EQ(infer("MatMul", {f32({1, L, 64}), f32({B, 1, 64, 32})}), "f32[b,1,text_len,32]");
  // 1-D operands: the vector dim disappears.
  EXPECT_EQ(infer("MatMul", {f32({64}), f32({B, 64, 32})}), "f32[b,32]");
  EXPECT_EQ(infer("MatMul", {f32({B, L, 64}), f32({64})}), "f32[b,text_len]");
  EXPECT_EQ(infer("MatMul", {f32({64}), f32({64})}), "f32[]");
  EXPECT_TRUE(mentions(rejection("MatMul", {f32({L, 64}), f32({32, 8})}), "mismatch"));
  EXPECT_TRUE(mentions(rejection("MatMul", {f32({2, L, 4}), f32({3, 4, 8})}), "broadcast"));
}

TEST(NnTypes, Gemm) {
  EXPECT_EQ(infer("Gemm", {f32({L, 64}), f32({32, 64}), f32({32})}, {{"transB", int64_t{1}}}),
            "f32[text_len,32]");
  EXPECT_EQ(infer("Gemm", {f32({64, L}), f32({64, 32}), std::nullopt}, {{"transA", int64_t{1}}}),
            "f32[text_len,32]");
  EXPECT_TRUE(mentions(rejection("Gemm", {f32({4, 8}), f32({8, 3}), f32({2, 3})}), "broadcast"));
  EXPECT_TRUE(mentions(rejection("Gemm", {f32({4, 8}), f32({7, 3})}), "mismatch"));
}

TEST(NnTypes, ConvGeometry) {
  // 3x3, pads 1: symbolic spatial dims stay.
  EXPECT_EQ(infer("Conv", {f32({B, 3, L, 32}), f32({16, 3, 3, 3})}, {{"pads", Ints{1, 1, 1, 1}}}),
            "f32[b,16,text_len,32]");
  // Stride 2, no padding: (32 - 3) / 2 + 1 = 15; symbolic only when exact.
  EXPECT_EQ(infer("Conv", {f32({1, 3, L, 32}), f32({16, 3, 3, 3})}, {{"strides", Ints{2, 2}}}),
            "f32[1,16,?,15]");
  // SAME_UPPER, stride 2: ceil(d / 2).
  EXPECT_EQ(infer("Conv", {f32({1, 4, L * Dim(2), 7}), f32({8, 2, 3, 3})},
                  {{"auto_pad", std::string("SAME_UPPER")}, {"strides", Ints{2, 2}}, {"group", int64_t{2}}}),
            "f32[1,8,text_len,4]");
  // 1-D with dilation: 10 - 2*(3-1) = 6.
  EXPECT_EQ(infer("Conv", {f32({1, 1, 10}), f32({1, 1, 3}), f32({1})}, {{"dilations", Ints{2}}}),
            "f32[1,1,6]");
  EXPECT_TRUE(mentions(rejection("Conv", {f32({1, 4, 5, 5}), f32({8, 3, 3, 3})}), "input channels"));
  EXPECT_TRUE(mentions(rejection("Conv", {f32({1, 1, 2, 2}), f32({1, 1, 3, 3})}), "does not fit"));
  EXPECT_TRUE(
      mentions(rejection("Conv", {f32({1, 1, 5, 5}), f32({1, 1, 3, 3})}, {{"strides", Ints{1}}}), "strides"));
}

TEST(NnTypes, Pooling) {
  EXPECT_EQ(
      infer("MaxPool", {f32({B, 3, 32, 32})}, {{"kernel_shape", Ints{2, 2}}, {"strides", Ints{2, 2}}}, 2),
      "f32[b,3,16,16] i64[b,3,16,16]");
  // ceil_mode: ceil((5 - 2) / 2) + 1 = 3.
  EXPECT_EQ(infer("AveragePool", {f32({1, 1, 5})},
                  {{"kernel_shape", Ints{2}}, {"strides", Ints{2}}, {"ceil_mode", int64_t{1}}}),
            "f32[1,1,3]");
  EXPECT_EQ(infer("GlobalAveragePool", {f32({B, 8, L, 4})}), "f32[b,8,1,1]");
  EXPECT_TRUE(
      mentions(rejection("MaxPool", {f32({1, 3, 32})}, {{"kernel_shape", Ints{2, 2}}}), "kernel_shape"));
}

TEST(NnTypes, NormalizationStatistics) {
  EXPECT_EQ(infer("LayerNormalization", {f32({B, L, 768}), f32({768}), f32({768})}, {}, 3),
            "f32[b,text_len,768] f32[b,text_len,1] f32[b,text_len,1]");
  EXPECT_EQ(infer("LayerNormalization", {f32({B, L, 768}), f32({L, 768})}, {{"axis", int64_t{1}}}, 2),
            "f32[b,text_len,768] f32[b,1,1]");
  EXPECT_TRUE(mentions(rejection("LayerNormalization", {f32({B, L, 768}), f32({L, 768})}), "broadcast"));
  EXPECT_EQ(infer("BatchNormalization", {f32({B, 3, L}), f32({3}), f32({3}), f32({3}), f32({3})}),
            "f32[b,3,text_len]");
  EXPECT_TRUE(mentions(
      rejection("BatchNormalization", {f32({B, 3, L}), f32({4}), f32({3}), f32({3}), f32({3})}), "mismatch"));
  EXPECT_TRUE(mentions(rejection("Softmax", {f32({B, L})}, {{"axis", int64_t{2}}}), "out of range"));
  EXPECT_EQ(infer("LogSoftmax", {f32({B, L})}, {{"axis", int64_t{0}}}), "f32[b,text_len]");
}

TEST(NnTypes, EinsumEquations) {
  EXPECT_EQ(infer("Einsum", {f32({B, 12, L, 64}), f32({B, 12, sym("k"), 64})},
                  {{"equation", std::string("bhqd,bhkd->bhqk")}}),
            "f32[b,12,text_len,k]");
  // Implicit output: the labels used once, sorted.
  EXPECT_EQ(infer("Einsum", {f32({L, 4}), f32({4, 5})}, {{"equation", std::string("ij,jk")}}),
            "f32[text_len,5]");
  // Ellipses broadcast like numpy.
  EXPECT_EQ(
      infer("Einsum", {f32({B, 1, L, 4}), f32({3, 4, 5})}, {{"equation", std::string("...ij,...jk->...ik")}}),
      "f32[b,3,text_len,5]");
  EXPECT_EQ(infer("Einsum", {f32({3, 5, 5})}, {{"equation", std::string("...ii ->...i")}}), "f32[3,5]");
  EXPECT_EQ(infer("Einsum", {f32({5}), f32({5})}, {{"equation", std::string("i,i")}}), "f32[]");
  EXPECT_TRUE(mentions(rejection("Einsum", {f32({2, 3})}, {{"equation", std::string("ijk->i")}}), "rank"));
  EXPECT_TRUE(
      mentions(rejection("Einsum", {f32({2, 3})}, {{"equation", std::string("ij->iz")}}), "not an input"));
  EXPECT_TRUE(mentions(rejection("Einsum", {f32({2, 3}), f32({4})}, {{"equation", std::string("ij,j->i")}}),
                       "mismatch"));
}

// ---- kernels ----

TEST(NnKernels, MatMulBroadcastsBatchesAndVectors) {
  // [2,1,2] x [2,1]: each batch row times the column.
  Tensor a = f32s({2, 1, 2}, {1, 2, 3, 4}), b = f32s({2, 1}, {10, 1});
  Tensor y = run("MatMul", {&a, &b})[0];
  EXPECT_EQ(y.shape(), (Ints{2, 1, 1}));
  expectNear(y, {12, 34});
  Tensor v = f32s({2}, {1, -1}), m = f32s({2, 2, 2}, {1, 2, 3, 4, 5, 6, 7, 8});
  Tensor w = run("MatMul", {&v, &m})[0];
  EXPECT_EQ(w.shape(), (Ints{2, 2}));
  expectNear(w, {-2, -2, -2, -2});
}

TEST(NnKernels, GemmTransposesAndScales) {
  Tensor a = f32s({2, 1}, {1, 2}), b = f32s({3, 2}, {1, 0, 0, 1, 1, 1}), c = f32s({3}, {1, 2, 3});
  // alpha * A^T B^T + beta * C = 2 * [[1, 2, 3]] + 10 * [1, 2, 3].
  Tensor y = run("Gemm", {&a, &b, &c},
                 {{"transA", int64_t{1}}, {"transB", int64_t{1}}, {"alpha", 2.0}, {"beta", 10.0}})[0];
  EXPECT_EQ(y.shape(), (Ints{1, 3}));
  expectNear(y, {12, 24, 36});
}

TEST(NnKernels, ConvWithPaddingStrideGroupsAndBias) {
  // 1-D, two groups of one channel each, kernel [1, 1] and [1, -1], pads 1, stride 2.
  Tensor x = f32s({1, 2, 4}, {1, 2, 3, 4, 10, 20, 30, 40});
  Tensor w = f32s({2, 1, 2}, {1, 1, 1, -1}), b = f32s({2}, {0.5f, 0});
  Tensor y =
      run("Conv", {&x, &w, &b}, {{"pads", Ints{1, 1}}, {"strides", Ints{2}}, {"group", int64_t{2}}})[0];
  EXPECT_EQ(y.shape(), (Ints{1, 2, 3}));
  // Windows over [0 x0 x1 x2 x3 0] at 0, 2, 4.
  expectNear(y, {1.5f, 5.5f, 4.5f, -10, -10, 40});
}

TEST(NnKernels, PoolingPaddingAndIndices) {
  Tensor x = f32s({1, 1, 3}, {1, 2, 3});
  std::map<std::string, Attribute> attrs = {{"kernel_shape", Ints{2}}, {"pads", Ints{1, 1}}};
  // Windows [pad 1] [1 2] [2 3] [3 pad].
  expectNear(run("AveragePool", {&x}, attrs)[0], {1, 1.5f, 2.5f, 3});
  attrs["count_include_pad"] = int64_t{1};
  expectNear(run("AveragePool", {&x}, attrs)[0], {0.5f, 1.5f, 2.5f, 1.5f});
  std::vector<Tensor> r = run("MaxPool", {&x}, {{"kernel_shape", Ints{2}}, {"pads", Ints{1, 1}}}, 2);
  expectNear(r[0], {1, 2, 3, 3});
  EXPECT_EQ((Ints(r[1].data<int64_t>(), r[1].data<int64_t>() + 4)), (Ints{0, 1, 2, 2}));
  // Indices in column-major order of the spatial dims.
  Tensor grid = f32s({1, 1, 2, 2}, {1, 4, 3, 2});
  r = run("MaxPool", {&grid}, {{"kernel_shape", Ints{2, 2}}, {"storage_order", int64_t{1}}}, 2);
  EXPECT_EQ(r[1].data<int64_t>()[0], 2);  // (0, 1) -> 0 + 1*2
}

TEST(NnKernels, SoftmaxFamily) {
  Tensor x = f32s({2, 2}, {0, std::log(3.0f), 1, 1});
  expectNear(run("Softmax", {&x})[0], {0.25f, 0.75f, 0.5f, 0.5f});
  expectNear(run("LogSoftmax", {&x})[0], {std::log(0.25f), std::log(0.75f), std::log(0.5f), std::log(0.5f)});
  // Hardmax: the first maximum wins.
  expectNear(run("Hardmax", {&x}, {{"axis", int64_t{0}}})[0], {0, 1, 1, 0});
}

TEST(NnKernels, Normalizations) {
  Tensor x = f32s({2, 2}, {1, 3, 2, 4}), scale = f32s({2}, {1, 2}), bias = f32s({2}, {0, 1});
  // Each row: mean in the middle, standard deviation 1.
  std::vector<Tensor> r = run("LayerNormalization", {&x, &scale, &bias}, {{"epsilon", 0.0}}, 3);
  expectNear(r[0], {-1, 3, -1, 3});
  expectNear(r[1], {2, 3});
  EXPECT_EQ(r[2].shape(), (Ints{2, 1}));
  expectNear(r[2], {1, 1});
  // BatchNorm, inference: per channel (x - mean) / sqrt(var + eps) * scale + bias.
  Tensor xb = f32s({1, 2, 1}, {5, 5}), mean = f32s({2}, {1, 3}), var = f32s({2}, {4, 1});
  expectNear(run("BatchNormalization", {&xb, &scale, &bias, &mean, &var}, {{"epsilon", 0.0}})[0], {2, 5});
  // InstanceNorm: each [n, c] plane to mean 0, variance 1.
  Tensor xi = f32s({1, 2, 2}, {0, 2, 1, 3});
  expectNear(run("InstanceNormalization", {&xi, &scale, &bias}, {{"epsilon", 0.0}})[0], {-1, 1, -1, 3});
}

TEST(NnKernels, EinsumTraceDiagonalAndContraction) {
  Tensor m = f32s({2, 2}, {1, 2, 3, 4});
  expectNear(run("Einsum", {&m}, {{"equation", std::string("ii->")}})[0], {5});
  expectNear(run("Einsum", {&m}, {{"equation", std::string("ii->i")}})[0], {1, 4});
  expectNear(run("Einsum", {&m}, {{"equation", std::string("ij->j")}})[0], {4, 6});
  Tensor v = f32s({2}, {1, 10});
  expectNear(run("Einsum", {&m, &v}, {{"equation", std::string("ij,j")}})[0], {21, 43});
  // Broadcast ellipsis: [2,1,2] with [2] over "...j,j->...".
  Tensor t = f32s({2, 1, 2}, {1, 1, 2, 2});
  expectNear(run("Einsum", {&t, &v}, {{"equation", std::string("...j,j->...")}})[0], {11, 22});
}
