// Shared helpers of the op unit tests: type and tensor builders, and building
// one op on fresh graph operands to infer its types or evaluate it.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "etac/eval/Evaluator.h"
#include "etac/ir/Error.h"
#include "etac/ir/OpRegistry.h"

namespace etac::test {

using Ints = std::vector<int64_t>;
using Floats = std::vector<float>;
using Attrs = std::map<std::string, Attribute>;

// ---- types and tensors ----

inline Dim sym(const char *s) {
  return Dim::symbol(s);
}
inline TensorType f32(std::vector<Dim> d) {
  return TensorType(DType::F32, std::move(d));
}
inline TensorType i64(std::vector<Dim> d) {
  return TensorType(DType::I64, std::move(d));
}

template <typename T>
Tensor tensor(DType dt, Ints shape, std::vector<T> v) {
  return Tensor::fromVector<T>(dt, std::move(shape), v);
}
inline Tensor f32s(Ints shape, Floats v) {
  return tensor<float>(DType::F32, std::move(shape), std::move(v));
}
// A 1-D i64 tensor of the values.
inline Tensor i64s(Ints v) {
  Ints shape{static_cast<int64_t>(v.size())};
  return tensor<int64_t>(DType::I64, std::move(shape), std::move(v));
}
inline Tensor i64Scalar(int64_t v) {
  return tensor<int64_t>(DType::I64, {}, {v});
}
inline Tensor zeros(DType dt, Ints shape) {
  return Tensor(dt, std::move(shape));
}
// An f32 scalar (rank 0).
inline Tensor scalar(double v) {
  return Tensor::scalar(DType::F32, v);
}
// A random f32 tensor of the shape, as randomInputs makes it from the seed.
inline Tensor randn(Ints shape, uint64_t seed) {
  Graph g;
  g.addInput("x", f32(std::vector<Dim>(shape.begin(), shape.end())));
  return randomInputs(g, {}, seed).at("x");
}

// The elements of `t` as Ts.
template <typename T = float>
std::vector<T> values(const Tensor &t) {
  return std::vector<T>(t.data<T>(), t.data<T>() + t.numel());
}

// ---- building and running one op ----

// An operand of a test op: a graph input of some type, a constant tensor, or
// absent (std::nullopt).
struct Operand {
  TensorType type;
  std::optional<Tensor> constant;
  bool absent = false;
  Operand(TensorType t) : type(std::move(t)) {}                  // NOLINT: implicit on purpose
  Operand(Tensor t) : type(t.type()), constant(std::move(t)) {}  // NOLINT
  Operand(std::nullopt_t) : type(TensorType::unranked(DType::F32)), absent(true) {}  // NOLINT
};

// Builds `kind` with `results` results on the operands and returns its
// inferred result types.
inline std::vector<TensorType> inferAll(const std::string &kind, const std::vector<Operand> &ins,
                                        Attrs attrs = {}, size_t results = 1) {
  Graph g;
  std::vector<Value *> vs;
  for (const Operand &o : ins) {
    if (o.absent)
      vs.push_back(nullptr);
    else if (o.constant)
      vs.push_back(g.addOp("Constant", {}, {{"value", *o.constant}}, {{"c", o.type}})->output());
    else
      vs.push_back(g.addInput("x" + std::to_string(vs.size()), o.type));
  }
  std::vector<std::pair<std::string, TensorType>> outs(results, {"r", TensorType::unranked(DType::F32)});
  return inferOpTypes(*g.addOp(kind, vs, std::move(attrs), outs));
}

// The inferred result types, joined by spaces.
inline std::string infer(const std::string &kind, const std::vector<Operand> &ins, Attrs attrs = {},
                         size_t results = 1) {
  std::string s;
  for (const TensorType &t : inferAll(kind, ins, std::move(attrs), results))
    s += (s.empty() ? "" : " ") + t.str();
  return s;
}

// The error message of an op whose type function must reject it.
inline std::string rejection(const std::string &kind, const std::vector<Operand> &ins, Attrs attrs = {},
                             size_t results = 1) {
  try {
    inferAll(kind, ins, std::move(attrs), results);
  } catch (const Error &e) {
    return e.what();
  }
  return "(accepted)";
}

// Runs `kind` on concrete operands (null: absent) through the evaluator and
// returns all its results.
inline std::vector<Tensor> run(const std::string &kind, const std::vector<const Tensor *> &ins,
                               Attrs attrs = {}, size_t results = 1) {
  Graph g;
  std::vector<Value *> vs;
  for (const Tensor *t : ins)
    vs.push_back(t ? g.addInput("x" + std::to_string(vs.size()), t->type()) : nullptr);
  std::vector<std::pair<std::string, TensorType>> outs(results, {"r", TensorType::unranked(DType::F32)});
  Op *op = g.addOp(kind, vs, std::move(attrs), outs);
  std::vector<TensorType> types = inferOpTypes(*op);
  for (size_t i = 0; i < results; ++i) op->output(i)->type = types.at(i);
  return evaluateOp(*op, ins);
}

// The only (first) result of run.
inline Tensor runOne(const std::string &kind, const std::vector<const Tensor *> &ins, Attrs attrs = {}) {
  return run(kind, ins, std::move(attrs)).at(0);
}

// ---- checks ----

inline void expectNear(const Tensor &t, const Floats &expected, float tol = 1e-5f) {
  Floats v = values<float>(t);
  ASSERT_EQ(v.size(), expected.size());
  for (size_t i = 0; i < v.size(); ++i) EXPECT_NEAR(v[i], expected[i], tol) << "element " << i;
}

// `a` has `b`'s shape and is within relative error `tol` of it (relativeError).
inline void expectClose(const Tensor &a, const Tensor &b, double tol = 1e-5) {
  ASSERT_EQ(a.shape(), b.shape());
  EXPECT_LE(relativeError(a, b), tol);
}

inline bool mentions(const std::string &msg, const char *what) {
  return msg.find(what) != std::string::npos;
}

}  // namespace etac::test
