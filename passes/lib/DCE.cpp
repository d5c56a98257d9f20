// dce: removes ops none of whose results reach a graph output.
#include "etac/passes/Pass.h"

namespace etac {

namespace {
class DcePass : public Pass {
 public:
  std::string name() const override { return "dce"; }
  std::string description() const override { return "Remove ops whose results are never used"; }
  bool run(Graph &g) override { return g.eraseDeadOps() > 0; }
};
}  // namespace

std::unique_ptr<Pass> createDcePass() {
  return std::make_unique<DcePass>();
}

}  // namespace etac
