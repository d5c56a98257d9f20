// Helpers shared by the evaluator's kernels: dtype dispatch and broadcasting.
#pragma once

#include <cstdint>
#include <vector>

#include "etac/eval/Evaluator.h"
#include "etac/ir/Error.h"

namespace etac::eval {

struct Half { uint16_t bits; };  // tag types: storage only, computed as float
struct BFloat16 { uint16_t bits; };

// Calls f(T{}) with T the C++ type of `dt`. f16/bf16 are not dispatched here:
// the evaluator computes them by converting to f32 around the kernel
// (see Evaluator.cpp), so kernels only see the types below.
template <typename F>
decltype(auto) dispatch(DType dt, F &&f) {
  switch (dt) {
    case DType::F32: return f(float{});
    case DType::F64: return f(double{});
    case DType::I8: return f(int8_t{});
    case DType::I16: return f(int16_t{});
    case DType::I32: return f(int32_t{});
    case DType::I64: return f(int64_t{});
    case DType::U8: return f(uint8_t{});
    case DType::U16: return f(uint16_t{});
    case DType::U32: return f(uint32_t{});
    case DType::U64: return f(uint64_t{});
    case DType::Bool: return f(bool{});
    default: fail("evaluator: element type ", dtypeName(dt), " is not supported by this kernel");
  }
}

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

}  // namespace etac::eval
