// Helpers shared by the op type functions.
#pragma once

#include "etac/ir/OpRegistry.h"

namespace etac::ops {

// Numpy-style broadcast of the types of inputs [first, last) (absent ones
// skipped); dtype of the result is that of the first present input.
TensorType broadcastTypes(InferContext &c, size_t first = 0, size_t last = SIZE_MAX);
// Broadcast of two dims: equal -> it; one is 1 -> the other; else unknown or error.
Dim broadcastDim(const Dim &a, const Dim &b, InferContext &c);
// Same shape, new dtype.
TensorType withDType(const TensorType &t, DType d);
// Normalises an axis of a ranked type; c.error() if out of range.
int64_t normAxis(InferContext &c, int64_t axis, int64_t rank);
// Requires that inputs [first,last) share one dtype.
void requireSameDType(InferContext &c, size_t first = 0, size_t last = SIZE_MAX);
// Values of a constant int tensor input, or nullopt.
std::optional<std::vector<int64_t>> constInts(InferContext &c, size_t i);

}  // namespace etac::ops
