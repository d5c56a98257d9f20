// cse: merges ops that compute the same thing: same kind, same operands, same
// attributes (constants: same type and bytes). Keeps the first; later
// duplicates' uses read it instead. Top level only, and never ops with
// regions (Blocks).
#include <functional>
#include <unordered_map>

#include "etac/ir/Printer.h"
#include "etac/passes/Pass.h"

namespace etac {

namespace {

// A key that is equal for ops CSE may merge; tensors enter by hash and are
// compared exactly on a key match.
std::string keyOf(const Op &op) {
  std::string k = op.kind + "(";
  for (const Value *in : op.inputs) k += (in ? in->name : std::string("_")) + ",";
  k += ")";
  for (const auto &[name, a] : op.attrs) {
    k += name + "=";
    if (attrKind(a) == AttrKind::Tensor) {
      const Tensor &t = std::get<Tensor>(a);
      // Unknown contents are equal to nothing: key them by the op's own value.
      if (t.isPlaceholder()) {
        k += "placeholder:" + op.output()->name;
        continue;
      }
      std::string_view bytes(static_cast<const char *>(t.raw()), t.nbytes());
      k += t.type().str() + "#" + std::to_string(std::hash<std::string_view>()(bytes));
    } else {
      k += printAttribute(a);
    }
    k += ";";
  }
  return k;
}

bool sameTensors(const Op &a, const Op &b) {
  for (const auto &[name, attr] : a.attrs)
    if (attrKind(attr) == AttrKind::Tensor &&
        !std::get<Tensor>(attr).bitwiseEqual(std::get<Tensor>(b.attrs.at(name))))
      return false;
  return true;
}

class CsePass : public Pass {
 public:
  std::string name() const override { return "cse"; }
  std::string description() const override { return "Merge ops that compute the same values"; }
  bool run(Graph &g) override {
    std::unordered_map<std::string, Op *> seen;
    bool changed = false;
    // replaceAllUsesWith may append ops: iterate over a snapshot.
    std::vector<Op *> ops;
    for (const auto &op : g.ops()) ops.push_back(op.get());
    for (Op *op : ops) {
      // Two Blocks with the same operands compute the same only if their
      // bodies do; comparing bodies is not worth it (two layers never read
      // the same operands), so ops with regions are never merged.
      if (!op->regions.empty()) continue;
      auto [it, inserted] = seen.emplace(keyOf(*op), op);
      if (inserted || !sameTensors(*it->second, *op)) continue;
      for (size_t i = 0; i < op->outputs.size(); ++i)
        g.replaceAllUsesWith(op->outputs[i], it->second->outputs[i]);
      changed = true;
    }
    if (changed) {
      g.topoSort();  // replaceAllUsesWith may add an Identity at the end
      g.eraseDeadOps();
    }
    return changed;
  }
};

}  // namespace

std::unique_ptr<Pass> createCsePass() {
  return std::make_unique<CsePass>();
}

}  // namespace etac
