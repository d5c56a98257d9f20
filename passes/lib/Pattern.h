// A small declarative pattern matcher for the fusion passes, in the spirit of
// MLIR's declarative rewrite rules. A pattern describes an op tree by
// structure, never by value names:
//
//   using namespace etac::pattern;
//   P gelu = op("Mul", {op("Mul", {any("x"), op("Add", {op("Erf", {op("Div", {any("x"), scalar(M_SQRT2)})}),
//                                                       scalar(1.0)})}),
//                       scalar(0.5)});
//
// - op(kind, operands): an op of that kind with exactly those operands, in
//   that order or, for the commutative Add and Mul, swapped; an optional name
//   captures the op (and its value) and an optional predicate checks it;
// - any(name): any value; a name bound twice must be the same value (x above);
// - constant(name, pred): the value of a Constant op whose tensor satisfies
//   `pred`; scalar(x, tol): every element equal to x within tol (relative);
// - oneOf({...}): the first alternative that matches;
// - absent(): an optional operand that is not given.
// Matching backtracks over commutative orders and alternatives. A match also
// requires that the tree has no side uses: the values of its ops other than
// the root are read only by ops of the tree and are not graph outputs, so
// replacing the root makes the whole tree dead.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "etac/ir/Graph.h"

namespace etac::pattern {

struct Node;
using P = std::shared_ptr<const Node>;

struct Node {
  enum class Kind { Any, Constant, Op, OneOf, Absent } kind;
  std::string name;                               // capture name, "" = none
  std::string opKind;                             // Op
  std::vector<P> operands;                        // Op: operands; OneOf: alternatives
  std::function<bool(const Value &)> valuePred;   // Any
  std::function<bool(const Tensor &)> constPred;  // Constant
  std::function<bool(const Op &)> opPred;         // Op
};

P any(std::string name = "", std::function<bool(const Value &)> pred = {});
P constant(std::string name, std::function<bool(const Tensor &)> pred = {});
P scalar(double x, double tol = 1e-6, std::string name = "");
P op(std::string kind, std::vector<P> operands, std::string name = "",
     std::function<bool(const Op &)> pred = {});
P oneOf(std::vector<P> alternatives);
// An absent optional operand; optional(p) = oneOf({absent(), p}).
P absent();
P optional(P p);

// Whether every element of `t` (at least one) is x within tol, relative to
// max(1, |x|).
bool allNear(const Tensor &t, double x, double tol = 1e-6);

struct Match {
  Op *root = nullptr;
  std::map<std::string, Value *> values;  // captured values (ops: their result)
  std::map<std::string, Op *> ops;        // captured ops
  std::set<Op *> tree;                    // every op matched by op(), root included

  Value *value(const std::string &name) const;          // throws if not captured
  const Tensor &tensor(const std::string &name) const;  // a captured constant's tensor
  Op *capturedOp(const std::string &name) const;
};

// Who reads each value, as the rewrite driver keeps it up to date; ops in
// `dead` (already replaced) do not count.
struct Uses {
  std::map<const Value *, std::set<const Op *>> users;
  std::set<const Op *> dead;
  explicit Uses(const Graph &g);
};

// Matches `pattern` (an op() or oneOf() of op()s) with `root` at its top,
// side uses included.
std::optional<Match> match(const P &pattern, Op *root, const Graph &g, const Uses &uses);

// What replaces a matched root: a new op, typed as the root's value.
struct Replacement {
  std::string kind;
  std::vector<Value *> inputs;
  std::map<std::string, Attribute> attrs;
};

struct Rewrite {
  P pattern;
  // The replacement for a match, or nullopt to decline (an extra condition).
  std::function<std::optional<Replacement>(const Match &)> build;
};

// Tries the rewrites, in order, at every op from the last to the first (so
// that the largest tree wins: Add(MatMul) before the MatMul alone). A
// replacement whose inferred type differs from the root's is declined. The
// new op goes where the root was and takes the root value's name; the
// replaced ops are erased at the end (with any other dead op). Returns the
// number of rewrites applied.
size_t applyRewrites(Graph &g, const std::vector<Rewrite> &rewrites);

}  // namespace etac::pattern
