// ScatterND and ScatterElements: the output starts as a copy of the data,
// then one update definition walks every element of `updates` in row-major
// order (serially, so duplicate indices combine in that order as the
// reference does: the last write wins for reduction "none") and combines it
// into the element its indices address. Indices wrap when negative and are
// checked (checkedIndex), so every write stays in the buffer.
#include "Kernels.h"

namespace etac::codegen::kernels {

namespace {

// out <- combine(out, u) for the op's `reduction` attribute.
Expr combine(const Op &op, Expr out, Expr u) {
  std::string r = op.getString("reduction", "none");
  if (r == "none") return u;
  if (r == "add") return out + u;
  if (r == "mul") return out * u;
  if (r == "max") return Halide::max(out, u);
  if (r == "min") return Halide::min(out, u);
  throw KernelUnsupported("reduction '" + r + "' is not supported");
}

// An RDom over every element of operand i, its dim 0 (innermost) first.
RDom allOf(Builder &b, size_t i) {
  Halide::Region ranges;
  for (size_t h = 0; h < b.inType(i).rank(); ++h)
    ranges.emplace_back(0, b.in(i).dim(static_cast<int>(h)).extent());
  return RDom(ranges, "u");
}

std::vector<Expr> varsOf(const RDom &r) {
  std::vector<Expr> e;
  for (int i = 0; i < r.dimensions(); ++i) e.push_back(r[i]);
  return e;
}

// out[indices[t..., :], j...] (op)= updates[t..., j...], indices [..., m].
std::optional<HalideKernel> scatterNdKernel(Builder &b) {
  const TensorType &dt = b.inType(0), &it = b.inType(1);
  int64_t r = static_cast<int64_t>(dt.rank()), q = static_cast<int64_t>(it.rank());
  int64_t m = staticExtent(it, q - 1);
  if (m < 1 || m > r)
    throw KernelUnsupported("the index tuple length (the indices' last dim) must be static");
  if (static_cast<int64_t>(b.inType(2).rank()) != q - 1 + r - m)
    throw KernelUnsupported("updates " + b.inType(2).str() + " do not match data " + dt.str() +
                            " and indices " + it.str());
  int64_t trailing = r - m;
  std::vector<Var> v = Builder::vars(r);
  Func out("scatter_nd");
  out(Builder::exprs(v)) = b.in(0)(Builder::exprs(v));
  RDom u = allOf(b, 2);
  std::vector<Expr> ue = varsOf(u), ii(q), at(r);
  for (int64_t h = 1; h < q; ++h) ii[h] = ue[trailing + h - 1];
  for (int64_t h = 0; h < trailing; ++h) at[h] = ue[h];
  for (int64_t k = 0; k < m; ++k) {
    int h = hdim(r, k);
    ii[0] = static_cast<int>(k);
    at[h] = checkedIndex(b.op, b.in(1)(ii), b.in(0).dim(h).extent());
  }
  out(at) = combine(b.op, out(at), b.in(2)(ue));
  b.schedule = "copy, then the updates in order";
  b.output(out);
  return b.finish();
}

// out[.., indices[i], ..] (op)= updates[i], the index replacing the axis
// coordinate of each element i of indices (and updates, of the same shape).
std::optional<HalideKernel> scatterElementsKernel(Builder &b) {
  const TensorType &dt = b.inType(0);
  int64_t r = static_cast<int64_t>(dt.rank());
  if (!(b.inType(1).dims == b.inType(2).dims))
    throw KernelUnsupported("indices " + b.inType(1).str() + " and updates " + b.inType(2).str() +
                            " must have the same shape");
  int64_t axis = b.op.getInt("axis", 0);
  if (axis < 0) axis += r;
  requireIndicesFit(b.op, 1, axis);
  int h = hdim(r, axis);
  std::vector<Var> v = Builder::vars(r);
  Func out("scatter_elements");
  out(Builder::exprs(v)) = b.in(0)(Builder::exprs(v));
  RDom u = allOf(b, 1);
  std::vector<Expr> ue = varsOf(u), at = ue;
  at[h] = checkedIndex(b.op, b.in(1)(ue), b.in(0).dim(h).extent());
  out(at) = combine(b.op, out(at), b.in(2)(ue));
  b.schedule = "copy, then the updates in order";
  b.output(out);
  return b.finish();
}

}  // namespace

void addScatterKernels(KernelTable &t) {
  t["ScatterND"] = {scatterNdKernel};
  t["ScatterElements"] = {scatterElementsKernel};
}

}  // namespace etac::codegen::kernels
