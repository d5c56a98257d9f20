// Rewrites shared by the canonicalizer's steps.
#pragma once

#include "etac/ir/Graph.h"

namespace etac {

// Bypasses ops that return their first operand unchanged (Identity, a Cast to
// the same type, x+0, x*1, a Reshape to the same static shape, ...).
bool bypassNoOps(Graph &g);

// Replaces run-time shape computations by shape-free ops:
// Range(0, Gather(Shape(x), i), 1) -> Positions(x){axis=i} (ShapeChains.cpp).
bool replaceShapeChains(Graph &g);

}  // namespace etac
