#include "etac/ir/Verifier.h"

#include <map>
#include <set>

#include "etac/ir/Error.h"
#include "etac/ir/OpRegistry.h"

namespace etac {

bool typesCompatible(const TensorType &recorded, const TensorType &inferred) {
  if (recorded.dtype != inferred.dtype) return false;
  if (!recorded.ranked || !inferred.ranked) return true;
  if (recorded.rank() != inferred.rank()) return false;
  for (size_t i = 0; i < recorded.rank(); ++i) {
    const Dim &a = recorded.dims[i], &b = inferred.dims[i];
    if (!a.isUnknown() && !b.isUnknown() && a != b) return false;
  }
  return true;
}

namespace {

// The values of the graphs enclosing a region, innermost last: a region op
// reading one of them breaks isolation, which deserves its own message.
using Scopes = std::vector<const std::set<const Value *> *>;

void verifyInto(const Graph &g, const std::string &where, const Scopes &outer,
                std::vector<std::string> &problems) {
  auto problem = [&](const std::string &msg) { problems.push_back(where + msg); };
  std::set<const Value *> defined;
  std::set<std::string> names;
  auto define = [&](const Value *v) {
    if (!names.insert(v->name).second) problem("value %" + v->name + " is defined twice");
    defined.insert(v);
  };
  auto isOuter = [&](const Value *v) {
    for (const auto *s : outer)
      if (s->count(v)) return true;
    return false;
  };
  for (const Value *v : g.inputs) define(v);
  // Shape values are derived afresh here rather than read from the values,
  // so that verification does not depend on derived data being up to date.
  std::map<const Value *, ShapeValue> shapeValues;
  auto valueOf = [&](const Value &v) -> const ShapeValue * {
    auto it = shapeValues.find(&v);
    return it == shapeValues.end() ? nullptr : &it->second;
  };
  Scopes inner = outer;
  inner.push_back(&defined);
  for (const auto &op : g.ops()) {
    for (size_t i = 0; i < op->inputs.size(); ++i) {
      const Value *in = op->inputs[i];
      if (!in || defined.count(in)) continue;
      if (isOuter(in))
        problem(op->describe() + ": operand " + std::to_string(i) + " (%" + in->name +
                ") is defined outside its body; a body reads only its inputs");
      else
        problem(op->describe() + ": operand " + std::to_string(i) + " (%" + in->name +
                ") is not defined before its use");
    }
    for (size_t i = 0; i < op->outputs.size(); ++i) {
      const Value *out = op->outputs[i];
      if (out->producer != op.get() || out->resultIndex != static_cast<int>(i))
        problem(op->describe() + ": result " + std::to_string(i) + " does not point back to its op");
      define(out);
    }
    for (size_t r = 0; r < op->regions.size(); ++r) {
      std::string in = where + "in " +
                       (op->regions.size() > 1 ? "region " + std::to_string(r) + " of " : "body of ") +
                       op->describe() + ": ";
      verifyInto(*op->regions[r], in, inner, problems);
    }
    try {
      InferredOp inferred = inferOp(*op, valueOf);
      for (size_t i = 0; i < inferred.types.size(); ++i) {
        if (!typesCompatible(op->outputs[i]->type, inferred.types[i]))
          problem(op->describe() + ": result %" + op->outputs[i]->name + " has type " +
                  op->outputs[i]->type.str() + " but the op gives " + inferred.types[i].str());
        // Only a value whose recorded type agrees with the inferred one.
        if (inferred.values[i] && op->outputs[i]->type == inferred.types[i])
          shapeValues[op->outputs[i]] = *inferred.values[i];
      }
    } catch (const Error &e) {
      problem(e.what());
    }
  }
  for (const Value *v : g.outputs)
    if (!defined.count(v))
      problem((outer.empty() ? "graph output %" : "body output %") + v->name + " is not defined" +
              (isOuter(v) ? " in the body (it is an outer value)" : ""));
  if (g.outputs.empty()) problem(outer.empty() ? "the graph has no outputs" : "the body has no outputs");
}

}  // namespace

std::vector<std::string> verifyGraph(const Graph &g) {
  std::vector<std::string> problems;
  verifyInto(g, "", {}, problems);
  return problems;
}

void verifyOrThrow(const Graph &g) {
  std::vector<std::string> problems = verifyGraph(g);
  if (problems.empty()) return;
  std::string msg = "invalid IR: " + problems[0];
  if (problems.size() > 1) msg += " (and " + std::to_string(problems.size() - 1) + " more)";
  throw Error(msg);
}

namespace {

// inferGraphTypes without resetting the inputs: a region's inputs hold what
// its op's operands are known to be.
void inferInto(Graph &g) {
  for (const auto &op : g.ops()) {
    for (const auto &body : op->regions) {
      if (body->inputs.size() == op->inputs.size())
        for (size_t i = 0; i < op->inputs.size(); ++i) {
          if (!op->inputs[i]) continue;
          body->inputs[i]->type = op->inputs[i]->type;
          body->inputs[i]->shapeValue = op->inputs[i]->shapeValue;
        }
      inferInto(*body);
    }
    InferredOp inferred = inferOp(*op);
    for (size_t i = 0; i < inferred.types.size(); ++i) {
      op->outputs[i]->type = inferred.types[i];
      op->outputs[i]->shapeValue = std::move(inferred.values[i]);
    }
  }
}

}  // namespace

void inferGraphTypes(Graph &g) {
  for (Value *v : g.inputs) v->shapeValue.reset();
  inferInto(g);
}

}  // namespace etac
