// Parser of the textual IR format described in Printer.h.
#pragma once

#include <memory>
#include <string>

#include "etac/ir/Graph.h"

namespace etac {

// Parses `text`; `filename` only labels error messages ("file:line:col: ...").
// Throws etac::Error on the first syntax or semantic error.
std::unique_ptr<Graph> parseGraph(const std::string &text, const std::string &filename = "<input>");
std::unique_ptr<Graph> parseGraphFile(const std::string &path);

}  // namespace etac
