// Outlining: moving a part of a graph into a Block op (ir/lib/ops/
// Structure.cpp) and back. The block-recognition pass finds a building block
// by its boundary values, collects the ops between them with opsBetween(),
// and outlines them with outlineBlock(); codegen may lower blocks again with
// inlineBlock(). Both keep the graph valid and its outputs' names; neither
// re-infers types (the types are unchanged).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "etac/ir/Graph.h"

namespace etac {

// Moves `ops` (ops of `g`, any order) into a new Block op {block, index}
// placed where they were, and returns it. Constant ops are never moved: each
// Constant read by a moved op is copied into the body (tensor storage is
// shared) and the outer one is left for DCE; Constants in `ops` are ignored.
// Operands: the non-constant values defined outside the set and read inside,
// in order of first use (ops in graph order, operands in order). Results:
// the values defined inside and read outside or returned by the graph, in
// definition order; they take the names of the values they replace, and the
// body keeps the names of the moved values. Throws etac::Error, leaving `g`
// unchanged, if the set has no non-constant op, an op not in `g`, or is not
// convex: a path that leaves the set and comes back would make the block
// depend on itself.
Op *outlineBlock(Graph &g, const std::vector<Op *> &ops, const std::string &block, int64_t index);

// The inverse: replaces `block` (a Block op of `g`) by copies of its body's
// ops, reading the block's operands; uses of its results read the copies.
// Copied values keep their body names where free in `g` (else a suffix);
// a result's name passes to the value that replaces it. Returns the copies.
std::vector<Op *> inlineBlock(Graph &g, Op *block);

// The non-constant ops of `g` that compute `exits` from `entries`: the
// backward slice from the exits, stopping at entry values, at Constant ops
// (not included) and at graph inputs; in graph order. What is outlined as a
// building block given its boundary (a layer's input and output, say).
std::vector<Op *> opsBetween(const Graph &g, const std::vector<Value *> &entries,
                             const std::vector<Value *> &exits);

}  // namespace etac
