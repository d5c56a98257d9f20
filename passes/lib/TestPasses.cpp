// Passes that exist to test the pass infrastructure.
//
// test-flip-sign deliberately breaks numerics (the first Add becomes a Sub) so
// that tests can check that --check-numerics names the pass that did it.
#include "etac/ir/OpKinds.h"
#include "etac/passes/Pass.h"

namespace etac {

namespace {
class TestFlipSignPass : public Pass {
 public:
  std::string name() const override { return "test-flip-sign"; }
  std::string description() const override { return "(test) turn the first Add into a Sub"; }
  bool run(Graph &g) override {
    for (const auto &op : g.ops())
      if (op->kind == kind::Add) {
        op->kind = "Sub";
        return true;
      }
    return false;
  }
};
}  // namespace

std::unique_ptr<Pass> createTestFlipSignPass() {
  return std::make_unique<TestFlipSignPass>();
}

}  // namespace etac
