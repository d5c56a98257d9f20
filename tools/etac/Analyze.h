// `etac analyze`: reports of the cost model (etac/passes/CostModel.h) for a
// dense model and its ILSA configurations, side by side, as a table or JSON.
#pragma once

#include <iosfwd>
#include <optional>
#include <string>
#include <vector>

#include "etac/passes/CostModel.h"
#include "etac/passes/FrameSeparable.h"

namespace etac {

// `--stream`: the frame-separable prefix (etac/passes/FrameSeparable.h) and
// what a streaming tick costs: the prefix of the one new frame plus the rest.
struct StreamCost {
  std::string images;  // "%images f32[1,3,6,3,32,32]"
  int64_t frameAxis = -1, frames = 0;
  size_t ops = 0, blocks = 0;  // top-level prefix ops, of which Blocks
  double prefixFlops = 0;      // all F frames
  std::string endOp, reason;   // where the prefix ends
  double frameFlops() const { return prefixFlops / static_cast<double>(frames); }
  double tickFlops(double full) const { return full - prefixFlops + frameFlops(); }
};
// The stream report of `g` after the pipeline; throws etac::Error if no op
// with arithmetic is computed per frame (naming where the prefix ends).
StreamCost streamCost(const Graph &g, const SymbolBindings &dims);

struct AnalyzedConfig {
  std::string name;  // "dense", "layer=4,prune=0.35", ...
  CostReport cost;
  // Sequence length after each LLM decoder layer (1-based by position).
  std::vector<int64_t> seqLenAfterLayer;
  std::optional<StreamCost> stream;  // with --stream
};

struct Analysis {
  std::string model;
  SymbolBindings dims;
  ParameterCount parameters;            // of the model as imported
  std::vector<AnalyzedConfig> configs;  // dense first
};

// The sequence length after each llm.layer block (after the ILSA gather at an
// ILSA layer), in layer order.
std::vector<int64_t> llmSequenceLengths(const Graph &g, const SymbolBindings &dims);

void printAnalysisTable(std::ostream &os, const Analysis &a);
void printAnalysisJson(std::ostream &os, const Analysis &a);

}  // namespace etac
