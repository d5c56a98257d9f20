// `etac compile --check-accuracy INPUTS_DIR`: the compiled library against
// the fp32 reference evaluator on one export's inputs. The library (bf16 or
// whatever --precision it was compiled with) is built with CMake beside OUT
// and its runner run on INPUTS_DIR/<input>.npy; the same optimised graph is
// evaluated in fp32 (etac/eval/Evaluator.h) on the same files; every output
// is compared: floats by max|lib - fp32| / max|fp32| (relativeError), ILSA's
// kept indices (ilsa_kept_layer<L>) by the Jaccard index of the kept sets
// per batch row, other integers element by element.
#pragma once

#include <map>
#include <string>

#include "etac/ir/Graph.h"

namespace etac {

// The fp32 inputs of `g` read from `dir`/<name>.npy, each checked against
// the input's dtype, rank and fixed dims; throws etac::Error naming the file.
std::map<std::string, Tensor> readInputsDir(const Graph &g, const std::string &dir);

struct AccuracyReport {
  double maxRelError = 0;   // over the float outputs
  std::string worstOutput;  // the float output of maxRelError
  double minJaccard = 1;    // over the ILSA kept sets (1 without ILSA)
  bool hasKept = false;
};

// Builds and runs the library in `outDir` (named `name`) on `feeds`' files in
// `inputsDir`, compares its outputs with `reference` (the fp32 evaluator's),
// prints one line per output and a summary to stdout. Throws etac::Error
// (the build's log kept and named) when the library does not build or run.
AccuracyReport checkAccuracy(const std::string &outDir, const std::string &name, const std::string &precision,
                             const std::string &inputsDir, const Graph &g,
                             const std::map<std::string, Tensor> &reference);

}  // namespace etac
