// The --ilsa spec: `layer=L,prune=P[,recycle=R][,strategy=S][,seed=N]`, with
// the rules and error cases of models/eta_vla.py IlsaSpec.parse. The budget
// (ilsaBudget) and the strategies live in etac/ir/Ilsa.h, beside the ILSA ops
// whose type functions use them.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "etac/ir/Ilsa.h"
#include "etac/passes/Pass.h"

namespace etac {

struct IlsaSpec {
  int layer = 0;                         // 1-based LLM decoder layer
  double prune = 0;                      // P: fraction of the present visual tokens to drop
  double recycle = kIlsaDefaultRecycle;  // R: fraction of the kept budget filled by diversity recycling
  std::string strategy = "ilsa";
  int64_t seed = 0;  // strategy=random only
};

// Parses a spec; throws etac::Error quoting it on a malformed item, an unknown
// or duplicate key, a missing layer= or prune=, a bad number, layer < 1, prune
// or recycle outside [0, 1], or an unknown strategy. (Whether the layer exists
// and is not used twice depends on the model: the caller checks that.)
IlsaSpec parseIlsaSpec(const std::string &text);

// The insert-ilsa pass (passes/lib/InsertIlsa.cpp) for these specs, one per
// ILSA layer. With keptOutputs, the kept indices of each ILSA layer (into
// that layer's input sequence) become extra graph outputs ilsa_kept_layer<L>.
std::unique_ptr<Pass> createInsertIlsaPass(std::vector<IlsaSpec> specs, bool keptOutputs);

}  // namespace etac
