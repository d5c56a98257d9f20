// Missed-optimization remarks: `etac opt --remarks`, like LLVM's
// -Rpass-missed. For the user whose export does not fuse, one line per
// Softmax, attention-like MatMul chain or norm-like subgraph left unfused
// after the pipeline, and per block kind that could not be formed:
//
//   remark: <pass>: <ONNX node names>: <pattern tried>: expected <X>, found <Y>
//
// A pass that declines a match it came close to says why, from anywhere in
// its code (a Rewrite's build callback, say), with one call:
//
//   remarkMissed("fuse-attention", {softmax, qk}, "attention",
//                "a constant scale", "Mul by '" + s->name + "', not a constant");
//
// Nothing is printed while passes run. The remarks go to the RemarkSink that
// the driver installs for the pipeline (ScopedRemarks); without one,
// remarkMissed does nothing (and costs nothing but the call). After the
// pipeline, missedFusionReport() looks at what is left: each leftover op is
// reported once, with the reason a pass recorded for it (the last one, so a
// later pass's word wins), else with the report's own structural diagnosis.
// Remarks about ops that a later pass did fuse are dropped.
//
// ONNX node names: the IR keeps the ONNX output names of values, and a torch
// export names outputs "<node>_output_<i>", so a node's name is its first
// result's name without that suffix (else the value name itself).
#pragma once

#include <string>
#include <vector>

#include "etac/ir/Graph.h"

namespace etac {

struct Remark {
  std::string pass;                // "fuse-attention"
  std::vector<std::string> nodes;  // ONNX node names, the anchor op first
  std::string pattern;             // "attention", "llm.layer", ...
  std::string expected, found;
  std::string line() const;  // the printed form, without a newline
};

struct RemarkSink {
  std::vector<Remark> remarks;  // in the order recorded
};

// Installs `sink` as where remarkMissed() records, for this thread, until
// destroyed (the previous sink is restored).
class ScopedRemarks {
 public:
  explicit ScopedRemarks(RemarkSink &sink);
  ~ScopedRemarks();
  ScopedRemarks(const ScopedRemarks &) = delete;
  ScopedRemarks &operator=(const ScopedRemarks &) = delete;

 private:
  RemarkSink *previous_;
};

// Whether a sink is installed (to skip building expensive messages).
bool remarksEnabled();

// Records that `pass` tried `pattern` at `ops` (the anchor op first, e.g. the
// Softmax) and declined: it expected `expected` and found `found`.
void remarkMissed(const std::string &pass, const std::vector<const Op *> &ops, const std::string &pattern,
                  const std::string &expected, const std::string &found);

// The ONNX node name of an op (see above).
std::string onnxNodeName(const Op &op);

// The remarks for `g` after the pipeline: one per leftover Softmax (alone or
// in an attention-like MatMul -> [scale/mask] -> Softmax -> MatMul chain),
// per norm-like subgraph (ReduceMean of x*x, Pow(x, 2) or (x - mean)^2 whose
// result reaches a Sqrt, Rsqrt, Reciprocal or Div), per fused Attention left
// outside any block, and per block kind (llm.layer, vit.block, tfm,
// decoder.layer) of which the graph has none although it has attention.
// Ops inside block bodies are included. In graph order.
std::vector<Remark> missedFusionReport(const Graph &g, const RemarkSink &recorded);

}  // namespace etac
