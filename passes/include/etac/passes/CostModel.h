// The cost model behind `etac analyze`: FLOPs, parameters and activation
// bytes of a graph at given values of its symbolic dims.
//
// Conventions (documented in README.md, "etac analyze"):
// - a multiply-add is 2 FLOPs; `macs` counts the multiply-adds of the
//   matrix products alone (what tools such as thop/fvcore call "FLOPs");
// - attention products are counted over the full Lq x Lk score matrix, also
//   when causal: this is the model's arithmetic, not the kernel's schedule;
// - element-wise ops cost one FLOP per output element, with fixed per-element
//   costs for the fused ones (GELU 8, SiLU 4, RMSNorm 4, LayerNorm 8,
//   softmax 5); data movement (Reshape, Transpose, Gather, ...) costs 0;
// - ops the model does not know are listed as `uncounted`, never guessed.
// The costs are part of each op's definition (OpDef::cost, OpTrait
// kNoArithmetic for 0), beside its type function; this file walks the graph
// and sums what the definitions say.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "etac/ir/Graph.h"
#include "etac/ir/OpRegistry.h"  // OpCost

namespace etac {

// The cost of one op whose operand and result types are static under
// `dims`; false if the cost model has no rule for the op's kind. Throws
// etac::Error naming the op if a dim has no value.
bool opCost(const Op &op, const SymbolBindings &dims, OpCost &cost);

struct CostReport {
  double flops = 0, macs = 0;
  std::map<std::string, OpCost> byKind;     // op kind -> total
  std::map<std::string, OpCost> byBlock;    // "llm.layer[3]", ..., "(outside blocks)"
  std::vector<std::string> blockOrder;      // byBlock keys in graph order
  std::map<std::string, size_t> uncounted;  // op kind -> number of ops
  double parameters = 0;                    // elements of floating-point constants (after folding)
  double parameterBytes = 0;
  double activationBytes = 0;  // all op results that are not constants
  double largestActivationBytes = 0;
  size_t ops = 0;  // ops counted, nested ones included, constants not
};

// Walks every op, nested block bodies included.
CostReport analyzeCost(const Graph &g, const SymbolBindings &dims);

// Elements and bytes of the floating-point constants (the weights).
struct ParameterCount {
  double elements = 0, bytes = 0;
};
ParameterCount countParameters(const Graph &g);

}  // namespace etac
