// Where the visual tokens are in the LLM input sequence, and of which camera
// view: what ILSA needs to tell visual from text positions.
//
// Two sources, in this order:
// 1. the exporter's metadata `etac.token_layout` (models/README.md): its
//    segments of kind "visual" give offset, length and view;
// 2. without it, the structure of the graph: the Concat along the sequence
//    axis that assembles the LLM input is traced operand by operand. An
//    operand that does not depend on the image input is text; one that does
//    is visual; an operand that is a Reshape [1, C, S, D] -> [1, C*S, D] of a
//    Concat along axis 2 interleaves per camera c the parts of that Concat
//    (text tags and visual tokens of view c); any other visual operand is one
//    view of its own, numbered in sequence order.
// Visual segments must have static lengths, and static offsets, or offsets
// relative to the end of the sequence when they follow the text of dynamic
// length (negative: L0 + offset, etac/ir/Ilsa.h); visual tokens between two
// texts of dynamic length are an error naming what was found.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "etac/ir/Graph.h"

namespace etac {

struct VisualSegment {
  int64_t offset = 0, length = 0, view = 0;  // offset < 0: end-relative (etac/ir/Ilsa.h)
};

struct TokenLayout {
  std::vector<VisualSegment> visual;  // in sequence order
  std::string source;                 // "metadata etac.token_layout" or "graph structure"

  int64_t visualTokens() const;
  int64_t views() const;  // 1 + the largest view id
  // [offset0, length0, view0, offset1, ...]: the ILSA ops' attribute.
  std::vector<int64_t> attribute() const;
};

// Parses the metadata text; throws etac::Error naming what is malformed.
TokenLayout parseTokenLayout(const std::string &json);

// The layout of `llmInput` ([1, L, D]), from the metadata if the graph has
// it, else traced from the graph (see above). Throws etac::Error if neither
// works.
TokenLayout findTokenLayout(const Graph &g, const Value &llmInput);

}  // namespace etac
