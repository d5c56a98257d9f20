#include "StackAllocations.h"

#include <map>
#include <optional>
#include <string>
#include <vector>

namespace etac::codegen {

namespace {

using namespace Halide;
using namespace Halide::Internal;

class ConstantExtents : public IRMutator {
  using IRMutator::visit;

  // The integer lets in scope whose values fold to constants.
  std::map<std::string, Expr> constants;

  Expr folded(const Expr &e) const { return simplify(constants.empty() ? e : substitute(constants, e)); }

  Stmt visit(const LetStmt *op) override {
    Expr value = mutate(op->value);
    Expr c = op->value.type().is_int() ? folded(value) : Expr();
    // The let shadows any outer one of its name, constant or not.
    std::optional<Expr> outer;
    if (auto it = constants.find(op->name); it != constants.end()) outer = it->second;
    if (c.defined() && as_const_int(c))
      constants[op->name] = c;
    else
      constants.erase(op->name);
    Stmt body = mutate(op->body);
    if (outer)
      constants[op->name] = *outer;
    else
      constants.erase(op->name);
    if (value.same_as(op->value) && body.same_as(op->body)) return op;
    return LetStmt::make(op->name, value, body);
  }

  Stmt visit(const Allocate *op) override {
    Stmt s = IRMutator::visit(op);
    const Allocate *a = s.as<Allocate>();
    std::vector<Expr> extents;
    bool changed = false;
    for (const Expr &e : a->extents) {
      Expr c = folded(e);
      bool literal = as_const_int(c) && !as_const_int(e);
      extents.push_back(literal ? c : e);
      changed = changed || literal;
    }
    if (!changed) return s;
    return Allocate::make(a->name, a->type, a->memory_type, extents, a->condition, a->body, a->new_expr,
                          a->free_function);
  }
};

}  // namespace

IRMutator *makeConstantExtentsPass() {
  return new ConstantExtents;
}

}  // namespace etac::codegen
