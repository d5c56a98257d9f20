// Helpers shared by the op type functions.
#pragma once

#include "etac/ir/OpRegistry.h"

namespace etac::ops {

// Numpy-style broadcast of the types of inputs [first, last) (absent ones
// skipped); dtype of the result is that of the first present input.
TensorType broadcastTypes(InferContext &c, size_t first = 0, size_t last = SIZE_MAX);
// Broadcast of two dims: equal -> it; one is 1 -> the other; else unknown or error.
Dim broadcastDim(const Dim &a, const Dim &b, InferContext &c);
// Numpy broadcast of two shapes.
std::vector<Dim> broadcastShapes(std::vector<Dim> a, std::vector<Dim> b, InferContext &c);
// Two dims that must be equal (`what` names them in the error): the one that
// says more, or c.error() if both are constants and differ.
Dim mergeDims(const Dim &a, const Dim &b, InferContext &c, const std::string &what);
// Same shape, new dtype.
TensorType withDType(const TensorType &t, DType d);
// Normalises an axis of a ranked type; c.error() if out of range.
int64_t normAxis(InferContext &c, int64_t axis, int64_t rank);
// Requires that inputs [first,last) share one dtype.
void requireSameDType(InferContext &c, size_t first = 0, size_t last = SIZE_MAX);
// Values of a constant int tensor input, or nullopt.
std::optional<std::vector<int64_t>> constInts(InferContext &c, size_t i);

// Shape rules that the evaluator's kernels share with the type functions
// (defined in Tensor.cpp and Nn.cpp of this folder).
// Slice of `dim` by constant bounds: the (start, end) positions after ONNX's
// clamping rules.
std::pair<Dim, Dim> sliceBounds(const Dim &dim, int64_t start, int64_t end, int64_t step);
// Number of elements of Range(start, limit, delta).
int64_t rangeLength(const Tensor &start, const Tensor &limit, const Tensor &delta);
// The [start, end) dims that a Shape op returns for an input of `rank`.
std::pair<int64_t, int64_t> shapeOpRange(const Op &op, int64_t rank);
// Output spatial dims of a windowed op (Conv, pools); fills the effective pads.
std::vector<Dim> windowOutputDims(const Op &op, const std::vector<Dim> &in, const std::vector<int64_t> &kernel,
                                  std::vector<int64_t> *pads);
// Einsum's equation as label indices per operand (last entry: the output).
std::vector<std::vector<int>> parseEinsum(const Op &op, const std::vector<size_t> &ranks);

}  // namespace etac::ops
