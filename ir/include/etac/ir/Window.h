// Sliding-window geometry of Conv and the pools (kernel_shape, strides,
// dilations, pads, auto_pad, ceil_mode), defined once (ir/lib/ops/Nn.cpp) for
// the type functions, the evaluator and the compiled kernels.
#pragma once

#include <cstdint>
#include <vector>

#include "etac/ir/Graph.h"

namespace etac::ops {

// The output spatial dims of a windowed op for input spatial dims `in` and,
// when `pads` is given, the pads [begin..., end...] actually applied
// (auto_pad SAME_* derives them from the input size, so they are exact only
// for constant dims). Throws etac::Error naming the op on bad attributes.
std::vector<Dim> windowOutputDims(const Op &op, const std::vector<Dim> &in,
                                  const std::vector<int64_t> &kernel, std::vector<int64_t> *pads);

}  // namespace etac::ops
