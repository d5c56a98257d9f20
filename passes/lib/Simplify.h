// Rewrites shared by the canonicalizer's steps.
#pragma once

#include "etac/ir/Graph.h"

namespace etac {

// Bypasses ops that return their first operand unchanged (Identity, a Cast to
// the same type, x+0, x*1, a Reshape to the same static shape, ...).
bool bypassNoOps(Graph &g);

}  // namespace etac
