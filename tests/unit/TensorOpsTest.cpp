// Data-movement ops: symbolic type functions (dims through Concat, Slice,
// Reshape, Gather, ...; shape operands that are not constants; rejected ops)
// and kernels on hand-computed values.
#include <gtest/gtest.h>

#include <climits>

#include "OpTestUtil.h"

using namespace etac;
using namespace etac::test;

namespace {

const Dim L = Dim::symbol("text_len");

}  // namespace

// ---- symbolic type functions ----

TEST(TensorTypes, ConcatAddsSymbolicDims) {
  EXPECT_EQ(infer("Concat", {f32({1, L, 128}), f32({1, 96, 128})}, {{"axis", int64_t{1}}}),
            "f32[1,text_len+96,128]");
  EXPECT_EQ(infer("Concat", {f32({1, L, 128}), f32({1, L, 128})}, {{"axis", int64_t{-2}}}),
            "f32[1,2*text_len,128]");
  // An unranked operand leaves the axis dim unknown but the others known.
  EXPECT_EQ(infer("Concat", {f32({1, L, 128}), TensorType::unranked(DType::F32)}, {{"axis", int64_t{1}}}),
            "f32[1,?,128]");
  // A constant beats a symbol for a dim both must have.
  EXPECT_EQ(infer("Concat", {f32({L, 4}), f32({8, 2})}, {{"axis", int64_t{1}}}), "f32[8,6]");
  EXPECT_NE(rejection("Concat", {f32({1, 2}), f32({1, 2, 3})}, {{"axis", int64_t{0}}}).find("ranks"),
            std::string::npos);
  EXPECT_NE(rejection("Concat", {f32({1, 2}), f32({3, 2})}, {{"axis", int64_t{1}}}).find("mismatch"),
            std::string::npos);
  EXPECT_NE(rejection("Concat", {f32({1}), f32({1})}, {{"axis", int64_t{1}}}).find("out of range"),
            std::string::npos);
}

TEST(TensorTypes, SliceByConstantsOnSymbolicDims) {
  TensorType x = f32({1, L + Dim(96), 128});
  EXPECT_EQ(infer("Slice", {x, i64s({4}), i64s({INT64_MAX}), i64s({1})}), "f32[1,text_len+92,128]");
  EXPECT_EQ(infer("Slice", {x, i64s({-1}), i64s({INT64_MAX}), i64s({1})}), "f32[1,1,128]");
  EXPECT_EQ(infer("Slice", {x, i64s({0}), i64s({-4}), i64s({-2})}), "f32[1,text_len+92,128]");
  // Every element backwards.
  EXPECT_EQ(infer("Slice", {x, i64s({-1}), i64s({INT64_MIN}), i64s({1}), i64s({-1})}),
            "f32[1,text_len+96,128]");
  EXPECT_EQ(infer("Slice", {x, i64s({0}), i64s({5}), i64s({1})}), "f32[1,5,128]");
  // A token layout cut at fixed offsets: constant bounds are taken to lie
  // inside a symbolic dim (text_len >= 16 here) unless provably outside.
  EXPECT_EQ(infer("Slice", {f32({L}), i64s({0}), i64s({4})}), "f32[4]");
  EXPECT_EQ(infer("Slice", {f32({L}), i64s({4}), i64s({16})}), "f32[12]");
  EXPECT_EQ(infer("Slice", {f32({L}), i64s({16}), i64s({INT64_MAX})}), "f32[text_len-16]");
  EXPECT_EQ(infer("Slice", {f32({L}), i64s({-3}), i64s({INT64_MAX})}), "f32[3]");
  // ... but unknown dims stay unknown.
  EXPECT_EQ(infer("Slice", {f32({Dim()}), i64s({0}), i64s({5})}), "f32[?]");
  EXPECT_EQ(infer("Slice", {f32({Dim()}), i64s({0}), i64s({INT64_MAX})}), "f32[?]");
  // Steps > 1 on a symbolic dim are affine only where they divide it.
  EXPECT_EQ(infer("Slice", {f32({L, L * Dim(2), 10}), i64s({0, 0, 1}), i64s({INT64_MAX, INT64_MAX, 10}),
                            i64s({0, 1, 2}), i64s({2, 2, 3})}),
            "f32[?,text_len,3]");
  // Out-of-range bounds clamp.
  EXPECT_EQ(infer("Slice", {f32({10}), i64s({-100}), i64s({100})}), "f32[10]");
  EXPECT_EQ(infer("Slice", {f32({10}), i64s({20}), i64s({100})}), "f32[0]");
}

TEST(TensorTypes, SliceWithNonConstantOperands) {
  TensorType x = f32({2, L, 64});
  TensorType starts = i64({1});
  // Known axes: only that dim is unknown.
  EXPECT_EQ(infer("Slice", {x, starts, i64s({INT64_MAX}), i64s({1})}), "f32[2,?,64]");
  // Default axes from the static length of starts: the leading dims.
  EXPECT_EQ(infer("Slice", {x, starts, i64({1})}), "f32[?,text_len,64]");
  // Non-constant axes: any dim may be sliced.
  EXPECT_EQ(infer("Slice", {x, i64s({0}), i64s({1}), i64({1})}), "f32[?,?,?]");
  EXPECT_NE(rejection("Slice", {x, i64s({0}), i64s({1}), i64s({1}), i64s({0})}).find("step"),
            std::string::npos);
  EXPECT_NE(rejection("Slice", {x, i64s({0}), i64s({1}), i64s({0, 1})}).find("same length"),
            std::string::npos);
}

TEST(TensorTypes, ReshapeWithConstantShape) {
  Dim b = sym("b");
  EXPECT_EQ(infer("Reshape", {f32({1, L, 768}), i64s({0, 0, 12, 64})}), "f32[1,text_len,12,64]");
  EXPECT_EQ(infer("Reshape", {f32({1, L, 12, 64}), i64s({0, -1, 768})}), "f32[1,text_len,768]");
  EXPECT_EQ(infer("Reshape", {f32({1, L + Dim(96), 128}), i64s({-1, 64})}), "f32[2*text_len+192,64]");
  EXPECT_EQ(infer("Reshape", {f32({b, L, 768}), i64s({0, 0, 2, -1})}), "f32[b,text_len,2,384]");
  // b*text_len is not affine.
  EXPECT_EQ(infer("Reshape", {f32({b, L, 768}), i64s({-1, 768})}), "f32[?,768]");
  // allowzero=1: a 0 is a real empty dim.
  EXPECT_EQ(infer("Reshape", {f32({0, 3}), i64s({3, 0})}, {{"allowzero", int64_t{1}}}), "f32[3,0]");
  EXPECT_NE(
      rejection("Reshape", {f32({0, 3}), i64s({0, -1})}, {{"allowzero", int64_t{1}}}).find("both 0 and -1"),
      std::string::npos);
  EXPECT_NE(rejection("Reshape", {f32({2, 3}), i64s({4, -1})}).find("cannot reshape"), std::string::npos);
  EXPECT_NE(rejection("Reshape", {f32({2, 3}), i64s({-1, -1})}).find("more than one -1"), std::string::npos);
  EXPECT_NE(rejection("Reshape", {f32({2, 3}), i64s({0, 0, 0})}).find("lacks"), std::string::npos);
}

TEST(TensorTypes, ShapeOperandsThatAreNotConstant) {
  // Rank from the static length of the shape operand, else unranked.
  EXPECT_EQ(infer("Reshape", {f32({1, L, 768}), i64({4})}), "f32[?,?,?,?]");
  EXPECT_EQ(infer("Reshape", {f32({1, L, 768}), i64({sym("k")})}), "f32[*]");
  EXPECT_EQ(infer("Expand", {f32({3, 1}), i64({4})}), "f32[?,?,3,?]");
  EXPECT_EQ(infer("ConstantOfShape", {i64({2})}), "f32[?,?]");
  EXPECT_EQ(infer("Tile", {f32({L, 2}), i64({2})}), "f32[?,?]");
  EXPECT_EQ(infer("Pad", {f32({L, 2}), i64({4})}), "f32[?,?]");
  EXPECT_EQ(infer("Unsqueeze", {f32({L, 2}), i64({1})}), "f32[?,?,?]");
  EXPECT_EQ(infer("Squeeze", {f32({1, L, 1}), i64({2})}), "f32[?]");
  EXPECT_EQ(infer("Range", {Tensor(i64Scalar(0)), TensorType(DType::I64, {}), Tensor(i64Scalar(1))}),
            "i64[?]");
  EXPECT_EQ(infer("Split", {f32({L, 6}), i64({2})}, {{"axis", int64_t{1}}}, 2),
            "f32[text_len,?] f32[text_len,?]");
}

TEST(TensorTypes, TorchShapeArithmetic) {
  // Shape -> Gather(scalar) -> Unsqueeze -> Concat, as torch exports compute shapes.
  TensorType x = f32({1, L, 768});
  EXPECT_EQ(infer("Shape", {x}), "i64[3]");
  EXPECT_EQ(infer("Shape", {x}, {{"start", int64_t{1}}, {"end", int64_t{-1}}}), "i64[1]");
  EXPECT_EQ(infer("Shape", {TensorType::unranked(DType::F32)}), "i64[?]");
  EXPECT_EQ(infer("Gather", {i64({3}), Tensor(i64Scalar(1))}, {{"axis", int64_t{0}}}), "i64[]");
  EXPECT_EQ(infer("Unsqueeze", {i64({}), i64s({0})}), "i64[1]");
  EXPECT_EQ(infer("Concat", {i64({1}), i64({1}), i64s({12, 64})}, {{"axis", int64_t{0}}}), "i64[4]");
  EXPECT_EQ(infer("Size", {x}), "i64[]");
}

TEST(TensorTypes, GatherKeepsSymbolicDims) {
  EXPECT_EQ(infer("Gather", {f32({sym("vocab"), 768}), i64({sym("b"), L})}), "f32[b,text_len,768]");
  EXPECT_EQ(infer("Gather", {f32({1, L, 768}), Tensor(i64Scalar(-1))}, {{"axis", int64_t{1}}}), "f32[1,768]");
  EXPECT_NE(rejection("Gather", {f32({4, 2}), Tensor(i64s({4}))}).find("out of range"), std::string::npos);
  EXPECT_NE(rejection("Gather", {f32({4, 2}), f32({1})}).find("i32 or i64"), std::string::npos);
  EXPECT_EQ(infer("GatherElements", {f32({L, 4}), i64({L, 2})}, {{"axis", int64_t{1}}}), "f32[text_len,2]");
  EXPECT_EQ(infer("GatherND", {f32({sym("b"), L, 8}), i64({sym("b"), 5, 1})}, {{"batch_dims", int64_t{1}}}),
            "f32[b,5,8]");
}

TEST(TensorTypes, AxesAndPermutations) {
  EXPECT_EQ(infer("Transpose", {f32({sym("b"), L, 12, 64})}, {{"perm", Ints{0, 2, 1, 3}}}),
            "f32[b,12,text_len,64]");
  EXPECT_EQ(infer("Transpose", {f32({L, 2, 3})}), "f32[3,2,text_len]");
  EXPECT_NE(rejection("Transpose", {f32({1, 2})}, {{"perm", Ints{0, 0}}}).find("permutation"),
            std::string::npos);
  EXPECT_EQ(infer("Unsqueeze", {f32({L, 8}), i64s({0, -1})}), "f32[1,text_len,8,1]");
  EXPECT_EQ(infer("Squeeze", {f32({1, L, 1}), i64s({0, -1})}), "f32[text_len]");
  // Without axes only constant dims can be known to be 1.
  EXPECT_EQ(infer("Squeeze", {f32({1, 4, 1})}), "f32[4]");
  EXPECT_EQ(infer("Squeeze", {f32({1, L})}), "f32[*]");
  EXPECT_NE(rejection("Squeeze", {f32({2, 3}), i64s({0})}).find("not 1"), std::string::npos);
  EXPECT_NE(rejection("Unsqueeze", {f32({2}), i64s({0, 0})}).find("repeated"), std::string::npos);
  EXPECT_EQ(infer("Flatten", {f32({sym("b"), L, 4, 8})}, {{"axis", int64_t{2}}}), "f32[?,32]");
  EXPECT_EQ(infer("Flatten", {f32({2, L, 4})}, {{"axis", int64_t{-1}}}), "f32[2*text_len,4]");
}

TEST(TensorTypes, BroadcastPadTileSplit) {
  EXPECT_EQ(infer("Expand", {f32({1, L, 1}), i64s({2, 1, 1, 64})}), "f32[2,1,text_len,64]");
  EXPECT_NE(rejection("Expand", {f32({3}), i64s({4})}).find("broadcast"), std::string::npos);
  EXPECT_EQ(infer("Pad", {f32({1, L}), i64s({0, 2, 0, 1})}), "f32[1,text_len+3]");
  EXPECT_NE(rejection("Pad", {f32({1, L}), i64s({0, 2})}).find("pads"), std::string::npos);
  EXPECT_EQ(infer("Tile", {f32({L, 3}), i64s({2, 1})}), "f32[2*text_len,3]");
  EXPECT_EQ(infer("Split", {f32({sym("b"), L * Dim(3)})}, {{"axis", int64_t{1}}}, 3),
            "f32[b,text_len] f32[b,text_len] f32[b,text_len]");
  EXPECT_EQ(infer("Split", {f32({L, 6}), i64s({2, 4})}, {{"axis", int64_t{1}}}, 2),
            "f32[text_len,2] f32[text_len,4]");
  EXPECT_NE(rejection("Split", {f32({7}), i64s({2, 4})}, {}, 2).find("add up"), std::string::npos);
  EXPECT_EQ(infer("TopK", {f32({L, 10}), i64s({3})}, {}, 2), "f32[text_len,3] i64[text_len,3]");
  EXPECT_EQ(infer("TopK", {f32({L, 10}), i64({1})}, {}, 2), "f32[text_len,?] i64[text_len,?]");
  EXPECT_EQ(infer("DepthToSpace", {f32({1, 8, L, 3})}, {{"blocksize", int64_t{2}}}), "f32[1,2,2*text_len,6]");
  EXPECT_NE(rejection("SpaceToDepth", {f32({1, 8, 3, 4})}, {{"blocksize", int64_t{2}}}).find("multiple"),
            std::string::npos);
  EXPECT_EQ(infer("NonZero", {f32({L, 2})}), "i64[2,?]");
  EXPECT_EQ(infer("OneHot", {i64({L}), Tensor(i64Scalar(10)), f32({2})}), "f32[text_len,10]");
}

// ---- kernels ----

TEST(TensorKernels, SliceBackwardsWithStep) {
  Tensor x = f32s({2, 5}, {0, 1, 2, 3, 4, 5, 6, 7, 8, 9});
  Tensor starts = i64s({-1}), ends = i64s({INT64_MIN}), axes = i64s({1}), steps = i64s({-2});
  Tensor y = run("Slice", {&x, &starts, &ends, &axes, &steps})[0];
  EXPECT_EQ(y.shape(), (Ints{2, 3}));
  EXPECT_EQ(values<float>(y), (std::vector<float>{4, 2, 0, 9, 7, 5}));
}

TEST(TensorKernels, TransposeAndReshape) {
  Tensor x = f32s({2, 3}, {1, 2, 3, 4, 5, 6});
  EXPECT_EQ(values<float>(run("Transpose", {&x})[0]), (std::vector<float>{1, 4, 2, 5, 3, 6}));
  Tensor shape = i64s({3, -1});
  Tensor r = run("Reshape", {&x, &shape})[0];
  EXPECT_EQ(r.shape(), (Ints{3, 2}));
  EXPECT_EQ(values<float>(r), (std::vector<float>{1, 2, 3, 4, 5, 6}));
}

TEST(TensorKernels, PadModes) {
  Tensor x = f32s({3}, {1, 2, 3});
  Tensor pads = i64s({2, 3}), value = f32s({}, {9});
  EXPECT_EQ(values<float>(run("Pad", {&x, &pads, &value})[0]), (std::vector<float>{9, 9, 1, 2, 3, 9, 9, 9}));
  EXPECT_EQ(values<float>(run("Pad", {&x, &pads}, {{"mode", std::string("reflect")}})[0]),
            (std::vector<float>{3, 2, 1, 2, 3, 2, 1, 2}));
  EXPECT_EQ(values<float>(run("Pad", {&x, &pads}, {{"mode", std::string("edge")}})[0]),
            (std::vector<float>{1, 1, 1, 2, 3, 3, 3, 3}));
  Tensor crop = i64s({-1, 0});  // negative pads remove elements
  EXPECT_EQ(values<float>(run("Pad", {&x, &crop})[0]), (std::vector<float>{2, 3}));
}

TEST(TensorKernels, TopKBreaksTiesByLowerIndex) {
  Tensor x = f32s({6}, {3, 1, 3, 2, 1, 3});
  Tensor k = i64s({4});
  std::vector<Tensor> r = run("TopK", {&x, &k}, {}, 2);
  EXPECT_EQ(values<float>(r[0]), (std::vector<float>{3, 3, 3, 2}));
  EXPECT_EQ(values<int64_t>(r[1]), (Ints{0, 2, 5, 3}));
  r = run("TopK", {&x, &k}, {{"largest", int64_t{0}}}, 2);
  EXPECT_EQ(values<float>(r[0]), (std::vector<float>{1, 1, 2, 3}));
  EXPECT_EQ(values<int64_t>(r[1]), (Ints{1, 4, 3, 0}));
}

TEST(TensorKernels, GatherAndScatter) {
  Tensor x = f32s({3, 2}, {1, 2, 3, 4, 5, 6});
  Tensor idx = i64s({-1, 0});
  EXPECT_EQ(values<float>(run("Gather", {&x, &idx})[0]), (std::vector<float>{5, 6, 1, 2}));
  Tensor tuples = Tensor::fromVector<int64_t>(DType::I64, {2, 2}, {2, 1, 0, 0});
  EXPECT_EQ(values<float>(run("GatherND", {&x, &tuples})[0]), (std::vector<float>{6, 1}));
  // ScatterElements add along axis 1: duplicates accumulate.
  Tensor where = Tensor::fromVector<int64_t>(DType::I64, {1, 3}, {1, 1, 0});
  Tensor upd = f32s({1, 3}, {10, 20, 30});
  EXPECT_EQ(values<float>(run("ScatterElements", {&x, &where, &upd},
                              {{"axis", int64_t{1}}, {"reduction", std::string("add")}})[0]),
            (std::vector<float>{31, 32, 3, 4, 5, 6}));
  Tensor bad = i64s({3});
  EXPECT_THROW(run("Gather", {&x, &bad}), Error);
}

TEST(TensorKernels, ShufflesAndConstructors) {
  // DepthToSpace DCR, blocksize 2: channel (bh*2 + bw) lands at (bh, bw).
  Tensor x = f32s({1, 4, 1, 1}, {1, 2, 3, 4});
  EXPECT_EQ(values<float>(run("DepthToSpace", {&x}, {{"blocksize", int64_t{2}}})[0]),
            (std::vector<float>{1, 2, 3, 4}));
  Tensor back = f32s({1, 1, 2, 2}, {1, 2, 3, 4});
  EXPECT_EQ(values<float>(run("SpaceToDepth", {&back}, {{"blocksize", int64_t{2}}})[0]),
            (std::vector<float>{1, 2, 3, 4}));
  Tensor shape = i64s({2, 2});
  EXPECT_EQ(values<float>(run("ConstantOfShape", {&shape})[0]), (std::vector<float>{0, 0, 0, 0}));
  Tensor start = i64Scalar(10), limit = i64Scalar(3), delta = i64Scalar(-3);
  EXPECT_EQ(values<int64_t>(run("Range", {&start, &limit, &delta})[0]), (Ints{10, 7, 4}));
  Tensor m = f32s({2, 3}, {1, 1, 1, 1, 1, 1});
  Tensor k = i64Scalar(1);
  EXPECT_EQ(values<float>(run("Trilu", {&m, &k})[0]), (std::vector<float>{0, 1, 1, 0, 0, 1}));
  EXPECT_EQ(values<float>(run("EyeLike", {&m}, {{"k", int64_t{-1}}})[0]),
            (std::vector<float>{0, 0, 0, 1, 0, 0}));
  Tensor tiles = i64s({1, 2});
  Tensor row = f32s({1, 2}, {1, 2});
  EXPECT_EQ(values<float>(run("Tile", {&row, &tiles})[0]), (std::vector<float>{1, 2, 1, 2}));
  Tensor nz = f32s({2, 2}, {0, 1, 2, 0});
  EXPECT_EQ(values<int64_t>(run("NonZero", {&nz})[0]), (Ints{0, 1, 1, 0}));
}
