#include "etac/ir/Verifier.h"

#include <map>
#include <set>

#include "etac/ir/Error.h"
#include "etac/ir/OpRegistry.h"

namespace etac {

// A recorded type is compatible with an inferred one if it says nothing the
// inferred type contradicts: same dtype, and where both know a dim, equal.
static bool compatible(const TensorType &recorded, const TensorType &inferred) {
  if (recorded.dtype != inferred.dtype) return false;
  if (!recorded.ranked || !inferred.ranked) return true;
  if (recorded.rank() != inferred.rank()) return false;
  for (size_t i = 0; i < recorded.rank(); ++i) {
    const Dim &a = recorded.dims[i], &b = inferred.dims[i];
    if (!a.isUnknown() && !b.isUnknown() && a != b) return false;
  }
  return true;
}

std::vector<std::string> verifyGraph(const Graph &g) {
  std::vector<std::string> problems;
  std::set<const Value *> defined;
  std::set<std::string> names;
  auto define = [&](const Value *v) {
    if (!names.insert(v->name).second) problems.push_back("value %" + v->name + " is defined twice");
    defined.insert(v);
  };
  for (const Value *v : g.inputs) define(v);
  // Shape values are derived afresh here rather than read from the values,
  // so that verification does not depend on derived data being up to date.
  std::map<const Value *, ShapeValue> shapeValues;
  auto valueOf = [&](const Value &v) -> const ShapeValue * {
    auto it = shapeValues.find(&v);
    return it == shapeValues.end() ? nullptr : &it->second;
  };
  for (const auto &op : g.ops()) {
    for (size_t i = 0; i < op->inputs.size(); ++i) {
      const Value *in = op->inputs[i];
      if (in && !defined.count(in))
        problems.push_back(op->describe() + ": operand " + std::to_string(i) + " (%" + in->name +
                           ") is not defined before its use");
    }
    for (size_t i = 0; i < op->outputs.size(); ++i) {
      const Value *out = op->outputs[i];
      if (out->producer != op.get() || out->resultIndex != static_cast<int>(i))
        problems.push_back(op->describe() + ": result " + std::to_string(i) +
                           " does not point back to its op");
      define(out);
    }
    try {
      InferredOp inferred = inferOp(*op, valueOf);
      for (size_t i = 0; i < inferred.types.size(); ++i) {
        if (!compatible(op->outputs[i]->type, inferred.types[i]))
          problems.push_back(op->describe() + ": result %" + op->outputs[i]->name + " has type " +
                             op->outputs[i]->type.str() + " but the op gives " + inferred.types[i].str());
        // Only a value whose recorded type agrees with the inferred one.
        if (inferred.values[i] && op->outputs[i]->type == inferred.types[i])
          shapeValues[op->outputs[i]] = *inferred.values[i];
      }
    } catch (const Error &e) {
      problems.push_back(e.what());
    }
  }
  for (const Value *v : g.outputs)
    if (!defined.count(v)) problems.push_back("graph output %" + v->name + " is not defined");
  if (g.outputs.empty()) problems.push_back("the graph has no outputs");
  return problems;
}

void verifyOrThrow(const Graph &g) {
  std::vector<std::string> problems = verifyGraph(g);
  if (problems.empty()) return;
  std::string msg = "invalid IR: " + problems[0];
  if (problems.size() > 1) msg += " (and " + std::to_string(problems.size() - 1) + " more)";
  throw Error(msg);
}

void inferGraphTypes(Graph &g) {
  for (Value *v : g.inputs) v->shapeValue.reset();
  for (const auto &op : g.ops()) {
    InferredOp inferred = inferOp(*op);
    for (size_t i = 0; i < inferred.types.size(); ++i) {
      op->outputs[i]->type = inferred.types[i];
      op->outputs[i]->shapeValue = std::move(inferred.values[i]);
    }
  }
}

}  // namespace etac
