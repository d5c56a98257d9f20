// The textual IR format (.etair). Example:
//
//   graph @tiny(%images: f32[1,3,6,3,32,32], %text_ids: i64[1,text_len]) {
//     meta "etac.config" = "tiny"
//     %w = Constant() {value = dense<f32[2]: 0.5, -1>} : f32[2]
//     %y = Add(%x, %w) : f32[1,text_len,2]
//     %a, %b = Split(%y) {axis = 2, split = [1, 1]} : f32[1,text_len,1], f32[1,text_len,1]
//     return %a
//   }
//
// An op with regions (a Block, see ir/lib/ops/Structure.cpp) prints each
// after its result types as a nested graph, one level deeper: its inputs,
// its ops, its return (values are named per graph, so a body may reuse outer
// names; it cannot read outer values):
//
//     %h = Block(%y) {block = "llm.layer", index = 0} : f32[1,text_len,2] {
//       inputs(%y: f32[1,text_len,2])
//       %s = Constant() {value = dense<f32[2]: 1.0, 2.0>} : f32[2]
//       %o = Mul(%y, %s) : f32[1,text_len,2]
//       return %o
//     }
//
// Printing then parsing gives back the same graph, and printing that gives the
// same text: floats are printed with enough digits to round-trip, large
// tensors as hex.
#pragma once

#include <ostream>
#include <string>

#include "etac/ir/Graph.h"

namespace etac {

struct PrintOptions {
  // Tensors with more elements than this print as an elided `dense<f32[..]: ...>`
  // placeholder that the parser rejects; -1 prints everything (exact).
  int64_t elideTensorsAbove = -1;
};

void printGraph(std::ostream &os, const Graph &g, const PrintOptions &opts = {});
std::string printGraph(const Graph &g, const PrintOptions &opts = {});
std::string printAttribute(const Attribute &a, const PrintOptions &opts = {});

}  // namespace etac
