#include "ScratchBound.h"

#include <algorithm>
#include <string>

#include "etac/runtime/Scratch.h"

namespace etac::codegen {

namespace {

using namespace Halide;
using namespace Halide::Internal;

// Walks the lowered body keeping an interval for every variable in scope
// (the argument extents, loop variables, lets), and at each heap Allocate
// the upper bound of its size. Allocations nest, so the live bytes along
// the current path are their sum; the peak is the largest such sum.
class Peak : public IRVisitor {
 public:
  Scope<Interval> scope;
  uint64_t live = 0, peak = 0;
  bool bounded = true;

 private:
  using IRVisitor::visit;

  std::optional<int64_t> upper(const Expr &e) {
    Interval i = bounds_of_expr_in_scope(e, scope);
    if (!i.has_upper_bound()) return std::nullopt;
    Expr u = simplify(i.max);
    if (const int64_t *c = as_const_int(u)) return *c;
    if (const uint64_t *c = as_const_uint(u)) return int64_t(*c);
    return std::nullopt;
  }

  Interval range(const Expr &e) {
    Interval i = bounds_of_expr_in_scope(e, scope);
    return Interval(i.has_lower_bound() ? simplify(i.min) : Interval::neg_inf(),
                    i.has_upper_bound() ? simplify(i.max) : Interval::pos_inf());
  }

  void visit(const LetStmt *op) override {
    op->value.accept(this);
    // A seeded name (an argument's extent or min) keeps its seed: its value
    // is a call into the buffer, which bounds cannot see through.
    bool seeded = scope.contains(op->name);
    if (!seeded) scope.push(op->name, range(op->value));
    op->body.accept(this);
    if (!seeded) scope.pop(op->name);
  }

  void visit(const For *op) override {
    Interval lo = range(op->min), n = range(op->extent);
    Expr hi =
        n.has_upper_bound() && lo.has_upper_bound() ? simplify(lo.max + n.max - 1) : Interval::pos_inf();
    scope.push(op->name, Interval(lo.min, hi));
    op->body.accept(this);
    scope.pop(op->name);
  }

  void visit(const Allocate *op) override {
    for (const Expr &e : op->extents) e.accept(this);
    uint64_t bytes = 0;
    bool heap = op->memory_type == MemoryType::Heap || op->memory_type == MemoryType::Auto;
    if (heap && op->new_expr.defined()) heap = false;  // a custom allocator, not halide_malloc
    if (heap) {
      int64_t constant = op->constant_allocation_size();
      // What CodeGen_Posix puts on the stack instead of calling halide_malloc.
      if (constant > 0 && op->memory_type == MemoryType::Auto &&
          can_allocation_fit_on_stack(constant * op->type.bytes()))
        heap = false;
    }
    if (heap) {
      uint64_t n = uint64_t(op->type.bytes());
      for (const Expr &e : op->extents) {
        std::optional<int64_t> u = upper(e);
        if (!u) {
          bounded = false;
          break;
        }
        n *= uint64_t(std::max<int64_t>(*u, 0));
      }
      // Halide pads heap allocations so that vector loads may run past the
      // end; a generous allowance instead of its exact rule.
      bytes = rt::scratchBlockBytes(n + 4 * uint64_t(op->type.bytes()) * 64);
    }
    live += bytes;
    peak = std::max(peak, live);
    op->body.accept(this);
    live -= bytes;
  }
};

// A lowering pass that changes nothing and keeps what it was given.
class Capture : public IRMutator {
 public:
  explicit Capture(Stmt *out) : out_(out) {}
  using IRMutator::mutate;
  Stmt mutate(const Stmt &s) override {
    *out_ = s;
    return s;
  }

 private:
  Stmt *out_;
};

}  // namespace

void captureLoweredBody(Pipeline &pipeline, Stmt *out) {
  pipeline.add_custom_lowering_pass(new Capture(out));
}

std::optional<uint64_t> peakScratchBytes(
    const Stmt &body, const std::vector<std::string> &argNames,
    const std::vector<std::vector<std::pair<int64_t, int64_t>>> &extents) {
  Peak p;
  for (size_t i = 0; i < argNames.size() && i < extents.size(); ++i)
    for (size_t d = 0; d < extents[i].size(); ++d) {
      std::string dim = std::to_string(d);
      auto [lo, hi] = extents[i][d];
      p.scope.push(argNames[i] + ".extent." + dim, Interval(Expr(int32_t(lo)), Expr(int32_t(hi))));
      p.scope.push(argNames[i] + ".min." + dim, Interval::single_point(Expr(int32_t(0))));
    }
  body.accept(&p);
  if (!p.bounded) return std::nullopt;
  return p.peak;
}

}  // namespace etac::codegen
