// Building new constants with the reference evaluator.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "etac/ir/Graph.h"

namespace etac {

// The (first) result of op `kind` {attrs} on constant operands, as the
// reference evaluator computes it: the passes that make new weights
// (pack-qkv's side-by-side q/k/v weights, fold-norm-scale's scaled ones)
// compute them as the op would. The ops are added to `g` before `before`
// only to be evaluated, then erased. Defined in FoldConstants.cpp.
Tensor evaluateOnConstants(Graph &g, const std::string &kind, const std::vector<Tensor> &operands,
                           std::map<std::string, Attribute> attrs, const Op *before);

}  // namespace etac
