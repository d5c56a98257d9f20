// `etac analyze`: reports of the cost model (etac/passes/CostModel.h) for a
// dense model and its ILSA configurations, side by side, as a table or JSON.
#pragma once

#include <iosfwd>
#include <string>
#include <vector>

#include "etac/passes/CostModel.h"

namespace etac {

struct AnalyzedConfig {
  std::string name;  // "dense", "layer=4,prune=0.35", ...
  CostReport cost;
  // Sequence length after each LLM decoder layer (1-based by position).
  std::vector<int64_t> seqLenAfterLayer;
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
