#include "etac/ir/OpRegistry.h"

#include "etac/ir/Error.h"

namespace etac {

const TensorType &InferContext::in(size_t i) const {
  if (!has(i)) error("operand " + std::to_string(i) + " is required");
  return *inputTypes[i];
}

void InferContext::error(const std::string &msg) const { fail(op.describe(), ": ", msg); }

OpRegistry &OpRegistry::get() {
  static OpRegistry *registry = [] {
    auto *r = new OpRegistry();
#define ETAC_OP_FAMILY(F) register##F##Ops(*r);
#include "etac/ir/Families.def"
#undef ETAC_OP_FAMILY
    return r;
  }();
  return *registry;
}

void OpRegistry::add(OpDef def) {
  check(!defs_.count(def.name), "internal: op '", def.name, "' defined twice");
  std::string name = def.name;
  defs_.emplace(name, std::move(def));
}

const OpDef *OpRegistry::find(const std::string &name) const {
  auto it = defs_.find(name);
  return it == defs_.end() ? nullptr : &it->second;
}

std::vector<std::string> OpRegistry::names() const {
  std::vector<std::string> r;
  for (const auto &[n, d] : defs_) r.push_back(n);
  return r;
}

static void checkCount(const Op &op, const char *what, size_t n, int lo, int hi) {
  if (static_cast<int>(n) < lo || (hi >= 0 && static_cast<int>(n) > hi)) {
    std::string range = hi < 0 ? "at least " + std::to_string(lo)
                        : lo == hi ? std::to_string(lo)
                                   : std::to_string(lo) + " to " + std::to_string(hi);
    fail(op.describe(), ": expects ", range, " ", what, ", got ", n);
  }
}

std::vector<TensorType> inferOpTypes(const Op &op) {
  const OpDef *def = OpRegistry::get().find(op.kind);
  if (!def) fail("unknown op '", op.kind, "'");
  checkCount(op, "operands", op.inputs.size(), def->minInputs, def->maxInputs);
  checkCount(op, "results", op.outputs.size(), def->minOutputs, def->maxOutputs);
  for (int i = 0; i < def->minInputs; ++i)
    check(op.inputs[i] != nullptr, op.describe(), ": operand ", i, " is required");
  for (const AttrSpec &spec : def->attrs) {
    auto it = op.attrs.find(spec.name);
    if (it == op.attrs.end()) {
      check(!spec.required, op.describe(), ": missing required attribute '", spec.name, "'");
      continue;
    }
    check(attrKind(it->second) == spec.kind, op.describe(), ": attribute '", spec.name,
          "' must be ", attrKindName(spec.kind), ", got ", attrKindName(attrKind(it->second)));
  }
  for (const auto &[name, value] : op.attrs) {
    bool known = false;
    for (const AttrSpec &spec : def->attrs) known |= spec.name == name;
    check(known, op.describe(), ": unknown attribute '", name, "'");
  }

  InferContext c{op, {}, {}, {}};
  for (const Value *v : op.inputs) {
    if (!v) {
      c.inputTypes.push_back(std::nullopt);
      c.constInputs.push_back(nullptr);
      continue;
    }
    c.inputTypes.push_back(v->type);
    bool isConst = v->producer && v->producer->kind == "Constant";
    c.constInputs.push_back(isConst ? &v->producer->getTensor("value") : nullptr);
  }
  def->inferTypes(c);
  check(c.results.size() == op.outputs.size(), "internal: type function of ", op.kind,
        " gave ", c.results.size(), " results for ", op.outputs.size(), " outputs");
  return c.results;
}

}  // namespace etac
