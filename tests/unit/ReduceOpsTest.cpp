// Reduce ops: symbolic type functions (kept dims stay symbolic, non-constant
// axes, rejected axes) and kernels on hand-computed values.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "etac/eval/Evaluator.h"
#include "etac/ir/Error.h"
#include "etac/ir/OpRegistry.h"

using namespace etac;

namespace {

Dim sym(const char *s) { return Dim::symbol(s); }
TensorType f32(std::vector<Dim> d) { return TensorType(DType::F32, std::move(d)); }
Tensor i64s(std::vector<int64_t> v) {
  return Tensor::fromVector<int64_t>(DType::I64, {static_cast<int64_t>(v.size())}, v);
}

// An operand of a test op: a value of some type, or a constant tensor.
struct Operand {
  TensorType type;
  std::optional<Tensor> constant;
  Operand(TensorType t) : type(std::move(t)) {}  // NOLINT: implicit on purpose
  Operand(Tensor t) : type(t.type()), constant(std::move(t)) {}  // NOLINT
};

// The inferred result type of `kind` on the operands.
std::string infer(const std::string &kind, const std::vector<Operand> &ins,
                  std::map<std::string, Attribute> attrs = {}) {
  Graph g;
  std::vector<Value *> vs;
  for (const Operand &o : ins)
    vs.push_back(o.constant ? g.addOp("Constant", {}, {{"value", *o.constant}}, {{"c", o.type}})->output()
                            : g.addInput("x" + std::to_string(vs.size()), o.type));
  Op *op = g.addOp(kind, vs, std::move(attrs), {{"r", TensorType::unranked(DType::F32)}});
  return inferOpTypes(*op).at(0).str();
}

// The error message of an op whose type function must reject it.
std::string rejection(const std::string &kind, const std::vector<Operand> &ins,
                      std::map<std::string, Attribute> attrs = {}) {
  try {
    infer(kind, ins, std::move(attrs));
  } catch (const Error &e) {
    return e.what();
  }
  return "(accepted)";
}

// Runs `kind` on concrete operands through the evaluator.
Tensor run(const std::string &kind, const std::vector<const Tensor *> &ins,
           std::map<std::string, Attribute> attrs = {}) {
  Graph g;
  std::vector<Value *> vs;
  for (const Tensor *t : ins) vs.push_back(g.addInput("x" + std::to_string(vs.size()), t->type()));
  Op *op = g.addOp(kind, vs, std::move(attrs), {{"r", TensorType::unranked(DType::F32)}});
  op->output()->type = inferOpTypes(*op).at(0);
  return evaluateOp(*op, ins).at(0);
}

template <typename T>
std::vector<T> values(const Tensor &t) {
  return std::vector<T>(t.data<T>(), t.data<T>() + t.numel());
}

using Ints = std::vector<int64_t>;

}  // namespace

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
  Tensor s = run("ReduceSum", {&x, &axes});
  EXPECT_EQ(s.shape(), (Ints{1, 2, 1}));
  EXPECT_EQ(values<float>(s), (std::vector<float>{0 + 1 + 4 + 5, 2 + 3 + 6 + 7}));
  Tensor all = run("ReduceSumSquare", {&x}, {{"keepdims", int64_t{0}}});
  EXPECT_EQ(all.rank(), 0u);
  EXPECT_EQ(all.data<float>()[0], 140.0f);  // 0+1+4+...+49
  Tensor mean = run("ReduceMean", {&x}, {{"axes", Ints{1}}});
  EXPECT_EQ(values<float>(mean), (std::vector<float>{1, 2, 5, 6}));
}

TEST(ReduceKernels, NormsExtremaAndIntegers) {
  Tensor v = Tensor::fromVector<float>(DType::F32, {2, 2}, {3, -4, 1e3f, 1e3f});
  std::vector<float> l2 = values<float>(run("ReduceL2", {&v}, {{"axes", Ints{1}}}));
  EXPECT_EQ(l2[0], 5.0f);
  EXPECT_FLOAT_EQ(l2[1], 1e3f * std::sqrt(2.0f));
  EXPECT_EQ(values<float>(run("ReduceL1", {&v}, {{"axes", Ints{1}}}))[0], 7.0f);
  // log(e^1000 + e^1000) does not overflow.
  EXPECT_FLOAT_EQ(values<float>(run("ReduceLogSumExp", {&v}, {{"axes", Ints{1}}}))[1],
                  1000.0f + std::log(2.0f));
  EXPECT_EQ(values<float>(run("ReduceMin", {&v}, {{"axes", Ints{0}}})), (std::vector<float>{3, -4}));

  float nan = std::numeric_limits<float>::quiet_NaN();
  Tensor withNaN = Tensor::fromVector<float>(DType::F32, {3}, {1, nan, 2});
  EXPECT_TRUE(std::isnan(run("ReduceMax", {&withNaN}).data<float>()[0]));

  Tensor ints = Tensor::fromVector<int32_t>(DType::I32, {4}, {-3, 2, 5, 3});
  EXPECT_EQ(run("ReduceProd", {&ints}).data<int32_t>()[0], -90);
  EXPECT_EQ(run("ReduceMean", {&ints}).data<int32_t>()[0], 1);  // 7/4 truncated
}

TEST(ReduceKernels, ArgExtremaAndCumSum) {
  Tensor x = Tensor::fromVector<float>(DType::F32, {2, 3}, {1, 5, 5, 7, 0, 7});
  EXPECT_EQ(values<int64_t>(run("ArgMax", {&x}, {{"axis", int64_t{1}}})), (Ints{1, 0}));
  EXPECT_EQ(values<int64_t>(run("ArgMax", {&x}, {{"axis", int64_t{1}}, {"select_last_index", int64_t{1}}})),
            (Ints{2, 2}));
  Tensor argmin = run("ArgMin", {&x}, {{"axis", int64_t{0}}, {"keepdims", int64_t{0}}});
  EXPECT_EQ(argmin.shape(), (Ints{3}));
  EXPECT_EQ(values<int64_t>(argmin), (Ints{0, 1, 0}));

  Tensor axis = Tensor::scalar(DType::I64, 1);
  EXPECT_EQ(values<float>(run("CumSum", {&x, &axis})), (std::vector<float>{1, 6, 11, 7, 7, 14}));
  EXPECT_EQ(values<float>(run("CumSum", {&x, &axis}, {{"exclusive", int64_t{1}}, {"reverse", int64_t{1}}})),
            (std::vector<float>{10, 5, 0, 7, 7, 0}));
}
