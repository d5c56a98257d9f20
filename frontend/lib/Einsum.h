// Einsum, decomposed at import into ops etac already has (Transpose,
// Unsqueeze, Squeeze, ReduceSum, Mul, MatMul), so that no pass, kernel or
// runtime routine needs to know it.
#pragma once

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "etac/ir/Graph.h"

namespace etac::onnx_import {

// Adds one single-result op to the graph, infers its type and returns the result.
using EmitOp = std::function<Value *(const std::string &kind, std::vector<Value *> inputs,
                                     std::map<std::string, Attribute> attrs)>;

// Lowers Einsum(`equation`) of `inputs` (ranked) through `emit`; returns the
// value computing it. The whole ONNX grammar is accepted (explicit or implicit
// output, '...' broadcast, a label repeated within one operand for a
// diagonal). Throws etac::Error with a message that does
// not name the node (the caller adds it).
Value *lowerEinsum(const std::string &equation, const std::vector<Value *> &inputs, const EmitOp &emit);

}  // namespace etac::onnx_import
