// Passes: each one does one thing to a Graph and says what it needs and what
// it preserves. Passes register themselves by name (PassRegistry) so that a
// pipeline can be written as text: --passes=fold-constants,dce,cse.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "etac/ir/Graph.h"

namespace etac {

class Pass {
 public:
  virtual ~Pass() = default;
  virtual std::string name() const = 0;
  virtual std::string description() const = 0;
  // Properties of the graph this pass relies on (established by an earlier
  // pass of the pipeline), and those it establishes. The pass manager refuses
  // a pipeline whose requirements are not met.
  virtual std::vector<std::string> needs() const { return {}; }
  virtual std::vector<std::string> establishes() const { return {}; }
  // Whether the pass keeps what the graph computes (up to rounding). Passes
  // that change it by design (insert-ilsa) say no, and --check-numerics
  // checks later passes against their result instead.
  virtual bool preservesNumerics() const { return true; }
  // Runs the pass; returns whether the graph changed.
  virtual bool run(Graph &g) = 0;
};

// Every pass: etac/passes/Passes.def lists them as ETAC_PASS(name, factory),
// each factory defined in the pass's own file.
#define ETAC_PASS(NAME, FACTORY) std::unique_ptr<Pass> FACTORY();
#include "etac/passes/Passes.def"
#undef ETAC_PASS

class PassRegistry {
 public:
  using Factory = std::function<std::unique_ptr<Pass>()>;
  static PassRegistry &get();
  void add(const std::string &name, Factory f);
  std::unique_ptr<Pass> create(const std::string &name) const;  // null if unknown
  std::vector<std::string> names() const;

 private:
  std::map<std::string, Factory> factories_;
};

// The default pipeline, as pass names.
std::vector<std::string> defaultPipeline();
// What etac compile runs after the pipeline (and ILSA insertion) to prepare
// lowering: inline-blocks, decompose-fused (PrepareLowering.cpp).
std::vector<std::string> loweringPipeline();

}  // namespace etac
