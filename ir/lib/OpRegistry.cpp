#include "etac/ir/OpRegistry.h"

#include <climits>
#include <map>

#include "etac/ir/Error.h"

namespace etac {

bool carriesShapeValue(const TensorType &t) {
  if (t.dtype != DType::I64 && t.dtype != DType::I32 && t.dtype != DType::Bool) return false;
  if (!t.ranked || t.rank() > 1) return false;
  std::optional<int64_t> n = t.numElements();
  return n && *n <= kMaxShapeValueElements;
}

std::optional<ShapeValue> shapeValueOf(const Tensor &t) {
  if (!carriesShapeValue(t.type())) return std::nullopt;
  ShapeValue v;
  for (int64_t i = 0; i < t.numel(); ++i) v.push_back(t.getInt(i));
  return v;
}

std::optional<ShapeValue> InferContext::shapeValue(size_t i) const {
  if (!has(i)) return std::nullopt;
  // A constant: its elements, whatever their number (a Pad of rank 9 has 18 pads).
  if (const Tensor *t = constant(i)) {
    if (isFloat(t->dtype()) || t->rank() > 1) return std::nullopt;
    ShapeValue v;
    for (int64_t k = 0; k < t->numel(); ++k) v.push_back(t->getInt(k));
    return v;
  }
  if (!carriesShapeValue(in(i)) || i >= inputValues.size() || !inputValues[i]) return std::nullopt;
  if (static_cast<int64_t>(inputValues[i]->size()) != *in(i).numElements()) return std::nullopt;
  return *inputValues[i];
}

void InferContext::setResultValue(size_t i, ShapeValue v) {
  if (resultValues.size() <= i) resultValues.resize(i + 1);
  resultValues[i] = std::move(v);
}

namespace {

// A result's shape value as stored: nullopt if the type cannot carry one or
// nothing is known; constants the element type cannot hold become unknown
// (an i32 sum that would wrap, a bool that is not 0 or 1).
std::optional<ShapeValue> normalizeValue(const Op &op, const TensorType &t, std::optional<ShapeValue> v) {
  if (!v || !carriesShapeValue(t)) return std::nullopt;
  check(static_cast<int64_t>(v->size()) == *t.numElements(), "internal: type function of ", op.kind,
        " gave a shape value of ", v->size(), " elements for ", t.str());
  bool known = false;
  for (Dim &d : *v) {
    if (d.isConstant()) {
      int64_t x = d.value();
      bool fits = t.dtype == DType::Bool  ? x == 0 || x == 1
                  : t.dtype == DType::I32 ? x >= INT32_MIN && x <= INT32_MAX
                                          : true;
      if (!fits) d = Dim::unknown();
    }
    known |= !d.isUnknown();
  }
  if (!known) return std::nullopt;
  return v;
}

}  // namespace

const TensorType &InferContext::in(size_t i) const {
  if (!has(i)) error("operand " + std::to_string(i) + " is required");
  return *inputTypes[i];
}

void InferContext::error(const std::string &msg) const {
  fail(op.describe(), ": ", msg);
}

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

OpDef &OpRegistry::at(const std::string &name) {
  auto it = defs_.find(name);
  check(it != defs_.end(), "internal: op '", name, "' is not defined");
  return it->second;
}

void OpRegistry::describe(const std::string &name, unsigned traits, CostFn cost) {
  OpDef &d = at(name);
  d.traits |= traits;
  if (cost) d.cost = std::move(cost);
}

bool opHas(const Op &op, OpTrait t) {
  const OpDef *d = OpRegistry::get().find(op.kind);
  return d && d->has(t);
}

namespace {

const Attribute &attrOrDefault(const Op &op, const std::string &name) {
  auto it = op.attrs.find(name);
  if (it != op.attrs.end()) return it->second;
  const OpDef *d = OpRegistry::get().find(op.kind);
  if (d)
    for (const AttrSpec &a : d->attrs)
      if (a.name == name && a.dflt) return *a.dflt;
  fail("internal: ", op.describe(), " has no attribute '", name, "' and its definition gives no default");
}

}  // namespace

double attrFloat(const Op &op, const std::string &name) {
  const Attribute &a = attrOrDefault(op, name);
  if (const double *f = std::get_if<double>(&a)) return *f;
  if (const int64_t *i = std::get_if<int64_t>(&a)) return static_cast<double>(*i);
  fail("internal: attribute '", name, "' of ", op.describe(), " is not a number");
}

int64_t attrInt(const Op &op, const std::string &name) {
  const Attribute &a = attrOrDefault(op, name);
  if (const int64_t *i = std::get_if<int64_t>(&a)) return *i;
  fail("internal: attribute '", name, "' of ", op.describe(), " is not an integer");
}

double numel(const std::vector<int64_t> &shape) {
  double n = 1;
  for (int64_t d : shape) n *= static_cast<double>(d);
  return n;
}

CostFn perResultElement(double flops) {
  return [flops](const Op &, const CostShapes &s) { return OpCost{flops * numel(s.out.at(0)), 0}; };
}

CostFn perOperandElement(double flops) {
  return [flops](const Op &, const CostShapes &s) { return OpCost{flops * numel(s.in.at(0)), 0}; };
}

std::vector<std::string> OpRegistry::names() const {
  std::vector<std::string> r;
  for (const auto &[n, d] : defs_) r.push_back(n);
  return r;
}

static void checkCount(const Op &op, const char *what, size_t n, int lo, int hi) {
  if (static_cast<int>(n) < lo || (hi >= 0 && static_cast<int>(n) > hi)) {
    std::string range = hi < 0     ? "at least " + std::to_string(lo)
                        : lo == hi ? std::to_string(lo)
                                   : std::to_string(lo) + " to " + std::to_string(hi);
    fail(op.describe(), ": expects ", range, " ", what, ", got ", n);
  }
}

InferredOp inferOp(const Op &op, const ShapeValueOf &valueOf, const TypeOf &typeOf) {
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
    check(attrKind(it->second) == spec.kind, op.describe(), ": attribute '", spec.name, "' must be ",
          attrKindName(spec.kind), ", got ", attrKindName(attrKind(it->second)));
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
      c.inputValues.push_back(nullptr);
      continue;
    }
    c.inputTypes.push_back(typeOf ? typeOf(*v) : v->type);
    bool isConst = v->producer && v->producer->kind == "Constant";
    c.constInputs.push_back(isConst ? &v->producer->getTensor("value") : nullptr);
    c.inputValues.push_back(valueOf ? valueOf(*v) : v->shapeValue ? &*v->shapeValue : nullptr);
  }
  def->inferTypes(c);
  check(c.results.size() == op.outputs.size(), "internal: type function of ", op.kind, " gave ",
        c.results.size(), " results for ", op.outputs.size(), " outputs");
  InferredOp r{std::move(c.results), {}};
  c.resultValues.resize(r.types.size());
  for (size_t i = 0; i < r.types.size(); ++i)
    r.values.push_back(normalizeValue(op, r.types[i], std::move(c.resultValues[i])));
  return r;
}

std::vector<TensorType> inferOpTypes(const Op &op) {
  return inferOp(op).types;
}

InferredOp inferRegion(const Graph &body, const std::vector<TensorType> &inputTypes,
                       const std::vector<const ShapeValue *> &inputValues) {
  check(inputTypes.size() == body.inputs.size(), "internal: inferRegion given ", inputTypes.size(),
        " types for ", body.inputs.size(), " inputs");
  // Side tables instead of the Values, so that verifying never writes.
  std::map<const Value *, TensorType> types;
  std::map<const Value *, ShapeValue> values;
  for (size_t i = 0; i < body.inputs.size(); ++i) {
    types[body.inputs[i]] = inputTypes[i];
    if (i < inputValues.size() && inputValues[i]) values[body.inputs[i]] = *inputValues[i];
  }
  auto typeOf = [&](const Value &v) -> const TensorType & {
    auto it = types.find(&v);
    if (it == types.end()) fail("%", v.name, " is not defined in the region before its use");
    return it->second;
  };
  auto valueOf = [&](const Value &v) -> const ShapeValue * {
    auto it = values.find(&v);
    return it == values.end() ? nullptr : &it->second;
  };
  for (const auto &op : body.ops()) {
    InferredOp r = inferOp(*op, valueOf, typeOf);
    for (size_t i = 0; i < r.types.size(); ++i) {
      types[op->outputs[i]] = r.types[i];
      if (r.values[i]) values[op->outputs[i]] = *r.values[i];
    }
  }
  InferredOp out;
  for (const Value *v : body.outputs) {
    out.types.push_back(typeOf(*v));
    const ShapeValue *sv = valueOf(*v);
    out.values.push_back(sv ? std::optional<ShapeValue>(*sv) : std::nullopt);
  }
  return out;
}

}  // namespace etac

namespace etac {

std::vector<OpPart> decompositionOf(const Op &op) {
  const OpDef *def = OpRegistry::get().find(op.kind);
  return def && def->decompose ? def->decompose(op) : std::vector<OpPart>{};
}

void inferDecomposed(InferContext &c) {
  std::vector<OpPart> parts = decompositionOf(c.op);
  check(parts.size() == c.op.outputs.size(), "internal: ", c.op.kind, " decomposes into ", parts.size(),
        " parts for ", c.op.outputs.size(), " results");
  for (const OpPart &part : parts) {
    std::vector<Value> values(part.operands.size());
    Op probe;
    probe.kind = part.kind;
    probe.attrs = part.attrs;
    for (size_t i = 0; i < part.operands.size(); ++i) {
      if (part.operands[i] < 0) {
        probe.inputs.push_back(nullptr);
        continue;
      }
      values[i].name = "operand" + std::to_string(part.operands[i]);
      values[i].type = c.in(static_cast<size_t>(part.operands[i]));
      probe.inputs.push_back(&values[i]);
    }
    Value out;
    out.name = "result";
    probe.outputs = {&out};
    try {
      c.results.push_back(inferOpTypes(probe).at(0));
    } catch (const Error &e) {
      fail(c.op.describe(), ": as ", part.kind, ": ", e.what());
    }
  }
}

void decomposeOp(Graph &g, Op *op) {
  std::vector<OpPart> parts = decompositionOf(*op);
  check(!parts.empty() && parts.size() == op->outputs.size(), "internal: ", op->describe(),
        " has no decomposition into one part per result");
  std::vector<Value *> fusedResults = op->outputs;
  for (size_t i = 0; i < parts.size(); ++i) {
    Value *fused = fusedResults[i];
    std::string name = fused->name;
    g.rename(fused, name + ".fused");
    std::vector<Value *> operands;
    for (int k : parts[i].operands) operands.push_back(k < 0 ? nullptr : op->input(static_cast<size_t>(k)));
    Op *part = g.addOp(parts[i].kind, operands, parts[i].attrs, {{name, fused->type}}, op);
    g.replaceAllUsesWith(fused, part->output());
  }
  g.eraseOps({op});
}

}  // namespace etac
