// The pass manager runs a pipeline of passes and provides the debugging
// tools every pass gets for free: printing the IR before/after passes, dumps
// to a folder (IR + Graphviz), timing, verification after each pass, and
// numerical bisection (--check-numerics: the first pass whose outputs move).
#pragma once

#include <iosfwd>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "etac/ir/Type.h"
#include "etac/passes/Pass.h"

namespace etac {

struct PassManagerOptions {
  bool verifyEach = false;
  bool printBeforeAll = false, printAfterAll = false, printChanged = false;
  std::set<std::string> printBefore, printAfter;  // pass names
  std::string dumpDir;                            // one NN-pass.etair + .dot per pass
  bool timePasses = false;
  bool checkNumerics = false;
  double numericsTolerance = 1e-4;  // max|after - before| / max|before|
  SymbolBindings dims;              // values of symbolic dims for --check-numerics
  std::string stopAfter;            // pass name
  std::ostream *log = nullptr;      // where printing and reports go (stderr if null)
};

class PassManager {
 public:
  explicit PassManager(PassManagerOptions opts = {});
  ~PassManager();

  void addPass(std::unique_ptr<Pass> p);
  // Adds passes from a comma-separated list of names; throws etac::Error
  // naming an unknown pass, or a pass whose requirements come too late.
  void addPipeline(const std::string &text);
  void addPipeline(const std::vector<std::string> &names);

  // Runs the pipeline; returns whether anything changed.
  bool run(Graph &g);
  std::vector<std::string> passNames() const;

 private:
  PassManagerOptions opts_;
  std::vector<std::unique_ptr<Pass>> passes_;
};

}  // namespace etac
