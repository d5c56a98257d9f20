// canonicalize: the clean-up every export needs, to a fixed point: fold
// constants, bypass no-op ops, replace shape chains by shape-free ops, merge
// duplicates, drop dead ops; then re-infer
// every type so that what folding learnt (static shapes) reaches the uses.
#include "Simplify.h"
#include "etac/ir/Verifier.h"
#include "etac/passes/Pass.h"

namespace etac {

namespace {

constexpr int kMaxRounds = 16;

class CanonicalizePass : public Pass {
 public:
  std::string name() const override { return "canonicalize"; }
  std::string description() const override {
    return "Fold constants, bypass no-ops, CSE and DCE to a fixed point";
  }
  std::vector<std::string> establishes() const override { return {"canonical"}; }
  bool run(Graph &g) override {
    std::unique_ptr<Pass> fold = createFoldConstantsPass(), cse = createCsePass(), dce = createDcePass();
    bool any = false;
    for (int round = 0; round < kMaxRounds; ++round) {
      bool changed = fold->run(g);
      changed |= bypassNoOps(g);
      changed |= replaceShapeChains(g);
      changed |= cse->run(g);
      changed |= dce->run(g);
      inferGraphTypes(g);
      any |= changed;
      if (!changed) break;
    }
    return any;
  }
};

}  // namespace

std::unique_ptr<Pass> createCanonicalizePass() {
  return std::make_unique<CanonicalizePass>();
}

}  // namespace etac
