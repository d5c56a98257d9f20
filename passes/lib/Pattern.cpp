// The declarative pattern matcher (Pattern.h): a backtracking matcher in
// continuation-passing style, and the rewrite driver of the fusion passes.
#include "Pattern.h"

#include <cmath>

#include "etac/ir/Error.h"
#include "etac/ir/OpKinds.h"
#include "etac/ir/OpRegistry.h"

namespace etac::pattern {

P any(std::string name, std::function<bool(const Value &)> pred) {
  return std::make_shared<Node>(Node{Node::Kind::Any, std::move(name), "", {}, std::move(pred), {}, {}});
}
P constant(std::string name, std::function<bool(const Tensor &)> pred) {
  return std::make_shared<Node>(Node{Node::Kind::Constant, std::move(name), "", {}, {}, std::move(pred), {}});
}
P scalar(double x, double tol, std::string name) {
  return constant(std::move(name), [x, tol](const Tensor &t) { return allNear(t, x, tol); });
}
P op(std::string kind, std::vector<P> operands, std::string name, std::function<bool(const Op &)> pred) {
  return std::make_shared<Node>(
      Node{Node::Kind::Op, std::move(name), std::move(kind), std::move(operands), {}, {}, std::move(pred)});
}
P oneOf(std::vector<P> alternatives) {
  return std::make_shared<Node>(Node{Node::Kind::OneOf, "", "", std::move(alternatives), {}, {}, {}});
}

P absent() {
  return std::make_shared<Node>(Node{Node::Kind::Absent, "", "", {}, {}, {}, {}});
}
P optional(P p) {
  return oneOf({absent(), std::move(p)});
}

bool allNear(const Tensor &t, double x, double tol) {
  if (t.numel() == 0 || !isFloat(t.dtype()) || t.isPlaceholder()) return false;
  for (int64_t i = 0; i < t.numel(); ++i)
    if (!(std::fabs(t.getDouble(i) - x) <= tol * std::max(1.0, std::fabs(x)))) return false;
  return true;
}

Value *Match::value(const std::string &name) const {
  auto it = values.find(name);
  check(it != values.end(), "pattern: nothing captured as '", name, "'");
  return it->second;
}
const Tensor &Match::tensor(const std::string &name) const {
  return value(name)->producer->getTensor("value");
}
Op *Match::capturedOp(const std::string &name) const {
  auto it = ops.find(name);
  check(it != ops.end(), "pattern: no op captured as '", name, "'");
  return it->second;
}

Uses::Uses(const Graph &g) {
  for (const auto &op : g.ops())
    for (const Value *in : op->inputs)
      if (in) users[in].insert(op.get());
}

namespace {

using Cont = std::function<bool(Match &)>;

// Binds `name` to v; false if it is bound to another value.
bool bind(Match &m, const std::string &name, Value *v) {
  if (name.empty()) return true;
  auto [it, fresh] = m.values.emplace(name, v);
  return fresh || it->second == v;
}

bool matchValue(const Node &p, Value *v, Match &m, const Cont &k);

// Operands [i, n) of `op` against p's operands in `order`.
bool matchOperands(const Node &p, const Op &o, const std::vector<size_t> &order, size_t i, Match &m,
                   const Cont &k) {
  if (i == order.size()) return k(m);
  return matchValue(*p.operands[i], o.inputs[order[i]], m,
                    [&](Match &mm) { return matchOperands(p, o, order, i + 1, mm, k); });
}

bool matchValue(const Node &p, Value *v, Match &m, const Cont &k) {
  Match saved = m;
  auto attempt = [&](bool ok) {
    if (ok && k(m)) return true;
    m = saved;
    return false;
  };
  switch (p.kind) {
    case Node::Kind::Absent:
      return !v && attempt(true);
    case Node::Kind::Any:
      return v && (!p.valuePred || p.valuePred(*v)) && attempt(bind(m, p.name, v));
    case Node::Kind::Constant:
      return constantOf(v) && (!p.constPred || p.constPred(*constantOf(v))) && attempt(bind(m, p.name, v));
    case Node::Kind::OneOf:
      for (const P &alt : p.operands)
        if (matchValue(*alt, v, m, k)) return true;
      return false;
    case Node::Kind::Op: {
      Op *o = v ? v->producer : nullptr;
      if (!o || o->kind != p.opKind || v->resultIndex != 0 || o->inputs.size() != p.operands.size())
        return false;
      if (p.opPred && !p.opPred(*o)) return false;
      std::vector<std::vector<size_t>> orders = {{}};
      for (size_t i = 0; i < p.operands.size(); ++i) orders[0].push_back(i);
      if ((p.opKind == "Add" || p.opKind == "Mul") && p.operands.size() == 2) orders.push_back({1, 0});
      for (const auto &order : orders) {
        if (!bind(m, p.name, v)) return false;
        if (!p.name.empty()) m.ops[p.name] = o;
        m.tree.insert(o);
        if (matchOperands(p, *o, order, 0, m, k)) return true;
        m = saved;
      }
      return false;
    }
  }
  return false;
}

// The tree's values other than the root's are read only inside the tree.
bool noSideUses(const Match &m, const Graph &g, const Uses &uses) {
  for (Op *o : m.tree) {
    if (o == m.root) continue;
    for (const Value *out : o->outputs) {
      if (g.isGraphOutput(out)) return false;
      auto it = uses.users.find(out);
      if (it == uses.users.end()) continue;
      for (const Op *user : it->second)
        if (!uses.dead.count(user) && !m.tree.count(const_cast<Op *>(user))) return false;
    }
  }
  return true;
}

}  // namespace

std::optional<Match> match(const P &pattern, Op *root, const Graph &g, const Uses &uses) {
  if (root->outputs.empty()) return std::nullopt;
  Match m;
  m.root = root;
  bool ok = matchValue(*pattern, root->outputs[0], m,
                       [&](Match &mm) { return mm.tree.count(root) && noSideUses(mm, g, uses); });
  if (!ok) return std::nullopt;
  return m;
}

namespace {

// Whether the replacement computes the root's type exactly.
bool typesAgree(const Replacement &r, const Value &root) {
  Value result;
  result.name = root.name;
  result.type = root.type;
  Op probe;
  probe.kind = r.kind;
  probe.inputs = r.inputs;
  probe.attrs = r.attrs;
  probe.outputs = {&result};
  try {
    std::vector<TensorType> types = inferOpTypes(probe);
    return types.size() == 1 && types[0] == root.type;
  } catch (const Error &) {
    return false;
  }
}

}  // namespace

size_t applyRewrites(Graph &g, const std::vector<Rewrite> &rewrites) {
  Uses uses(g);
  std::vector<Op *> ops;
  for (const auto &o : g.ops()) ops.push_back(o.get());
  size_t count = 0;
  for (auto it = ops.rbegin(); it != ops.rend(); ++it) {
    Op *root = *it;
    if (uses.dead.count(root)) continue;
    for (const Rewrite &rw : rewrites) {
      std::optional<Match> m = match(rw.pattern, root, g, uses);
      if (!m) continue;
      std::optional<Replacement> r = rw.build(*m);
      if (!r || !typesAgree(*r, *root->outputs[0])) continue;
      Value *old = root->outputs[0];
      std::string name = old->name;
      // The fused value takes the root's name (replaceAllUsesWith does it for
      // graph outputs, whose names are the model's interface).
      if (!g.isGraphOutput(old)) g.rename(old, name + ".fused");
      Op *fused = g.addOp(r->kind, r->inputs, r->attrs, {{name, old->type}}, root);
      g.replaceAllUsesWith(old, fused->output());
      uses.users[fused->output()] = uses.users[old];
      for (const Value *in : fused->inputs)
        if (in) uses.users[in].insert(fused);
      for (Op *o : m->tree) uses.dead.insert(o);
      ++count;
      break;
    }
  }
  if (count) g.eraseDeadOps();
  return count;
}

}  // namespace etac::pattern
