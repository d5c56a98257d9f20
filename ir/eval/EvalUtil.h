// Helpers shared by the evaluator's kernels: broadcasting, shapes (and, from
// DTypeDispatch.h, dtype dispatch).
#pragma once

#include <cstdint>
#include <vector>

#include "etac/eval/Evaluator.h"
#include "etac/ir/DTypeDispatch.h"
#include "etac/ir/Error.h"

namespace etac::eval {

// The shapes of a kernel's signature.
using EvalResults = std::vector<Tensor>;   // results
using Args = std::vector<const Tensor *>;  // operands (null: absent)
using Shape = std::vector<int64_t>;

// Row-major strides of a shape.
std::vector<int64_t> stridesOf(const std::vector<int64_t> &shape);

// Numpy-style broadcast of several shapes; throws if incompatible.
std::vector<int64_t> broadcastShape(const std::vector<std::vector<int64_t>> &shapes);

// For each output element (row-major over `out`), the flat index into an
// input of shape `in` broadcast to `out`.
std::vector<int64_t> broadcastIndex(const std::vector<int64_t> &in, const std::vector<int64_t> &out);

// Normalises an axis in [-rank, rank) to [0, rank); throws otherwise.
int64_t normAxis(int64_t axis, int64_t rank, const Op &op);

// The result shapes of `op` on concrete operands: its type function, seeing
// every operand as a constant, gives static types (and checks the operands),
// so shape rules live in one place and kernels only move elements.
std::vector<std::vector<int64_t>> resultShapes(const Op &op, const std::vector<const Tensor *> &in);

// Product of shape[first, last).
int64_t product(const std::vector<int64_t> &shape, size_t first, size_t last);

// dispatch() over f32/f64 only, for the ops defined on floating point.
template <typename F>
decltype(auto) dispatchFloat(DType dt, F &&f) {
  if (dt == DType::F32) return f(float{});
  if (dt == DType::F64) return f(double{});
  fail("element type ", dtypeName(dt), " is not supported (expected f32 or f64)");
}

}  // namespace etac::eval
