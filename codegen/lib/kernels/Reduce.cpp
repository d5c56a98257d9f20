// ReduceSum / ReduceMean / ReduceMax over constant axes (keepdims or not):
// one RDom over the reduced dims, the output vectorised where its innermost
// dim is kept (the reduction then runs over whole vectors).
#include <algorithm>
#include <limits>

#include "Kernels.h"

namespace etac::codegen::kernels {

std::optional<Kernel> reduceKernel(Builder &b) {
  const Op &op = b.op;
  const TensorType &xt = b.inType(0), &o = b.outType();
  int64_t rank = static_cast<int64_t>(xt.rank());
  std::vector<int64_t> axes;
  if (op.kind == "ReduceSum") {
    if (b.has(1)) {
      const Tensor *c = constantOperand(op, 1);
      if (!c) return std::nullopt;  // axes computed at run time
      axes = c->toInts();
    }
    if (axes.empty() && op.getInt("noop_with_empty_axes", 0)) return std::nullopt;
  } else {
    axes = op.getInts("axes", {});
  }
  if (axes.empty())
    for (int64_t a = 0; a < rank; ++a) axes.push_back(a);
  for (int64_t &a : axes) a = a < 0 ? a + rank : a;
  bool keep = op.getInt("keepdims", 1) != 0;

  // RDom over the reduced dims, innermost first.
  Halide::Region ranges;
  std::vector<int64_t> sorted = axes;
  std::sort(sorted.rbegin(), sorted.rend());
  Expr count = 1.f;
  for (int64_t a : sorted) {
    Expr e = b.in(0).dim(hdim(rank, a)).extent();
    ranges.emplace_back(0, e);
    count = count * Halide::cast<float>(e);
  }
  RDom r(ranges, "r");
  std::vector<Var> v = Builder::vars(o.rank());
  std::vector<Expr> idx(rank);
  int next = 0, ov = 0;
  for (int64_t a = rank; a-- > 0;) {  // Halide dims, innermost first
    bool reduced = std::find(axes.begin(), axes.end(), a) != axes.end();
    if (reduced) {
      idx[hdim(rank, a)] = r[next++];
      if (keep) ++ov;
    } else {
      idx[hdim(rank, a)] = v[ov++];
    }
  }
  Func acc("reduce");
  std::vector<Expr> ve = Builder::exprs(v);
  Expr x = b.in(0)(idx);
  if (op.kind == "ReduceMax") {
    acc(ve) = x.type().is_float() ? Expr(-std::numeric_limits<float>::infinity()) : x.type().min();
    acc(ve) = Halide::max(acc(ve), x);
  } else {
    acc(ve) = Halide::Internal::make_zero(x.type());
    acc(ve) += x;
  }
  Func out("reduced");
  out(ve) = op.kind == "ReduceMean" ? acc(ve) / count : acc(ve);
  b.schedule = scheduleElementwise(b, out, v, o);
  if (o.rank() > 0 && b.manual()) {
    // Accumulate a vector of outputs at once, per vector of the output.
    int64_t inner = staticExtent(o, o.rank() - 1);
    int vw = inner >= 0 && inner < b.vec() ? static_cast<int>(std::max<int64_t>(inner, 1)) : b.vec();
    acc.compute_at(out, v[0]);
    acc.vectorize(v[0], vw, Halide::TailStrategy::GuardWithIf);
    acc.update().vectorize(v[0], vw, Halide::TailStrategy::GuardWithIf);
    b.schedule += "; reduction per output vector";
  }
  b.output(out);
  return b.finish();
}

}  // namespace etac::codegen::kernels
