// Helpers shared by the op type functions.
#pragma once

#include "etac/ir/OpRegistry.h"
#include "etac/ir/Window.h"  // windowOutputDims

namespace etac::ops {

// Numpy-style broadcast of the types of inputs [first, last) (absent ones
// skipped); dtype of the result is that of the first present input.
TensorType broadcastTypes(InferContext &c, size_t first = 0, size_t last = SIZE_MAX);
// Broadcast of two dims: equal -> it; one is 1 -> the other; a constant
// against a symbolic or unknown dim -> the constant; else unknown or error.
Dim broadcastDim(const Dim &a, const Dim &b, InferContext &c);
// Small conveniences of the type functions.
inline std::vector<Dim> unknownDims(size_t n) {
  return std::vector<Dim>(n, Dim::unknown());
}
inline std::string str(int64_t v) {
  return std::to_string(v);
}
inline void result(InferContext &c, TensorType t) {
  c.results.push_back(std::move(t));
}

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
// Values of an int operand known at compile time: a constant tensor, or a
// shape value whose elements are all constants; else nullopt.
std::optional<std::vector<int64_t>> constInts(InferContext &c, size_t i);

// Shape values (OpRegistry.h).
// Operand i's shape value or, when none is known but the operand could carry
// one, as many unknown elements as it has; nullopt otherwise.
std::optional<ShapeValue> shapeValueOrUnknown(InferContext &c, size_t i);
// Result `to` gets operand `from`'s shape value unchanged (Identity, Cast,
// Reshape, Squeeze, ...), when both can carry one with the same element count.
void passShapeValue(InferContext &c, size_t from, size_t to = 0);
// Symbolic bounds, every symbol taken to be at least 1 (a dynamic dim is
// never empty; see the slicing rules in Tensor.cpp): the smallest value `d`
// can take, nullopt when unbounded below or unknown; and whether a <= b for
// every such binding.
std::optional<int64_t> lowerBound(const Dim &d);
bool provablyLE(const Dim &a, const Dim &b);

// Traits and costs (OpRegistry.h) given family-wide: the kinds registered
// in `r` that are not in `before` (r.names() taken before the family's adds).
std::vector<std::string> addedSince(const OpRegistry &r, const std::vector<std::string> &before);
// A matrix product of m x k by k x n: 2mkn FLOPs, mkn multiply-adds.
OpCost productCost(double m, double k, double n);
// Attention(q, k, v, mask?, positions?, inv_freq?) (Etac.cpp; q, k, v may be
// packed in operand 0, etac/ir/PackedQkv.h): QK^T and PV
// over the full score matrix, softmax, and RoPE on q and k when positions
// are given; ILSAAttention costs it plus its scoring branch.
OpCost attentionCost(const Op &op, const CostShapes &s);

// Shape rules that the evaluator's kernels share with the type functions
// (defined in Tensor.cpp and Nn.cpp of this folder).
// Slice of `dim` by constant bounds: the effective start and the length, per
// ONNX's clamping rules.
std::pair<Dim, Dim> sliceBounds(const Dim &dim, int64_t start, int64_t end, int64_t step);
// The same for symbolic bounds (shape values such as text_len); unknown where
// the sign of a bound (from the start or from the end) is not decidable.
std::pair<Dim, Dim> sliceBoundsSymbolic(const Dim &dim, const Dim &start, const Dim &end, int64_t step);
// Number of elements of Range(start, limit, delta).
int64_t rangeLength(const Tensor &start, const Tensor &limit, const Tensor &delta);
// The [start, end) dims that a Shape op returns for an input of `rank`.
std::pair<int64_t, int64_t> shapeOpRange(const Op &op, int64_t rank);
// Einsum's equation as label indices per operand (last entry: the output).
std::vector<std::vector<int>> parseEinsum(const Op &op, const std::vector<size_t> &ranks);

}  // namespace etac::ops
