// Graphviz rendering of a graph, for pass dumps: `dot -Tsvg x.dot -o x.svg`.
#pragma once

#include <ostream>

#include "etac/ir/Graph.h"

namespace etac {

void printDot(std::ostream &os, const Graph &g);

}  // namespace etac
