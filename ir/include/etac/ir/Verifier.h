// The structural verifier: SSA well-formedness (every operand defined before
// use, unique names, graph outputs defined), every op known to the registry
// and valid against its definition, and every value's recorded type
// compatible with what the op's type function infers. Regions (Block bodies)
// are verified the same way, recursively, and must be isolated from above:
// a body op reads only values of its own body.
#pragma once

#include <string>
#include <vector>

#include "etac/ir/Graph.h"

namespace etac {

// A recorded type is compatible with an inferred one if it says nothing the
// inferred type contradicts: same dtype, and where both know a dim, equal.
bool typesCompatible(const TensorType &recorded, const TensorType &inferred);

// All problems found, one message each; empty if the graph is valid.
std::vector<std::string> verifyGraph(const Graph &g);
// Throws etac::Error with the first problems found.
void verifyOrThrow(const Graph &g);

// Re-runs the type functions of every op in order and stores the results as
// the value types, and the derived shape values (Value::shapeValue) with them
// (used after import and after rewrites). Regions first take their op's
// operand types as their input types (operand i = region input i, the
// convention of Block) and are re-inferred the same way.
void inferGraphTypes(Graph &g);

}  // namespace etac
