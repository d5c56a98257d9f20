// The structural verifier: SSA well-formedness (every operand defined before
// use, unique names, graph outputs defined), every op known to the registry
// and valid against its definition, and every value's recorded type
// compatible with what the op's type function infers.
#pragma once

#include <string>
#include <vector>

#include "etac/ir/Graph.h"

namespace etac {

// All problems found, one message each; empty if the graph is valid.
std::vector<std::string> verifyGraph(const Graph &g);
// Throws etac::Error with the first problems found.
void verifyOrThrow(const Graph &g);

// Re-runs the type functions of every op in order and stores the results as
// the value types, and the derived shape values (Value::shapeValue) with them
// (used after import and after rewrites).
void inferGraphTypes(Graph &g);

}  // namespace etac
