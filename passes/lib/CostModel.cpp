// FLOPs and sizes per op; see CostModel.h for the conventions.
#include "etac/passes/CostModel.h"

#include <algorithm>
#include <functional>

#include "etac/ir/Error.h"
#include "etac/ir/OpKinds.h"
#include "etac/ir/OpRegistry.h"

namespace etac {

namespace {

using Shape = std::vector<int64_t>;

Shape concreteShape(const Op &op, const Value &v, const SymbolBindings &dims) {
  if (!v.type.ranked) fail(op.describe(), ": '", v.name, "' has no rank; analyze needs static types");
  Shape s;
  for (const Dim &d : v.type.dims) {
    std::optional<int64_t> n = d.evaluate(dims);
    if (!n) {
      std::string what = d.isUnknown() ? "an unknown dim" : "dim '" + d.str() + "'";
      fail(op.describe(), ": '", v.name, "' has ", what, "; give its symbols with --dim NAME=N");
    }
    s.push_back(*n);
  }
  return s;
}

}  // namespace

bool opCost(const Op &op, const SymbolBindings &dims, OpCost &cost) {
  const OpDef *def = OpRegistry::get().find(op.kind);
  if (!def || (!def->cost && !def->has(kNoArithmetic))) return false;
  if (!def->cost) {
    cost = {};
    return true;
  }
  CostShapes s;
  for (const Value *v : op.inputs) s.in.push_back(v ? concreteShape(op, *v, dims) : Shape{});
  for (const Value *v : op.outputs) s.out.push_back(concreteShape(op, *v, dims));
  cost = def->cost(op, s);
  return true;
}

namespace {

void add(OpCost &to, const OpCost &c) {
  to.flops += c.flops;
  to.macs += c.macs;
}

// `block` names the top-level block an op belongs to ("llm.layer[3]");
// nested blocks (the TFM's temporal blocks) count toward their outer block.
void walk(const Graph &g, const SymbolBindings &dims, const std::string &block, CostReport &r) {
  for (const auto &opPtr : g.ops()) {
    const Op &op = *opPtr;
    if (op.kind == kind::Constant) continue;
    if (op.kind == kind::Block) {  // its results are its body's values
      std::string name =
          block.empty() ? op.getString("block", "") + "[" + std::to_string(op.getInt("index")) + "]" : block;
      walk(*op.regions.at(0), dims, name, r);
      continue;
    }
    for (const Value *v : op.outputs) {
      double bytes = numel(concreteShape(op, *v, dims)) * static_cast<double>(dtypeSize(v->type.dtype));
      r.activationBytes += bytes;
      r.largestActivationBytes = std::max(r.largestActivationBytes, bytes);
    }
    ++r.ops;
    OpCost c;
    if (!opCost(op, dims, c)) {
      ++r.uncounted[op.kind];
      continue;
    }
    std::string where = block.empty() ? "(outside blocks)" : block;
    add(r.byKind[op.kind], c);
    if (!r.byBlock.count(where)) r.blockOrder.push_back(where);
    add(r.byBlock[where], c);
    r.flops += c.flops;
    r.macs += c.macs;
  }
}

}  // namespace

CostReport analyzeCost(const Graph &g, const SymbolBindings &dims) {
  CostReport r;
  walk(g, dims, "", r);
  ParameterCount p = countParameters(g);
  r.parameters = p.elements;
  r.parameterBytes = p.bytes;
  return r;
}

ParameterCount countParameters(const Graph &g) {
  ParameterCount p;
  walkOps(g, [&](const Op &op) {
    if (op.kind != kind::Constant) return;
    const Tensor &t = op.getTensor("value");
    if (!isFloat(t.dtype())) return;
    p.elements += static_cast<double>(t.numel());
    p.bytes += static_cast<double>(t.numel() * dtypeSize(t.dtype()));
  });
  return p;
}

}  // namespace etac
