// Gather (embedding lookup and gather along any axis by i64 indices),
// GatherND (slices picked by index tuples, with batch dims) and Positions.
// Indices are normalised as ONNX says (negative counts from the end) and
// checked (checkedIndex: one out of range fails the run).
#include "Kernels.h"

namespace etac::codegen::kernels {

HalideKernel gatherKernel(Builder &b) {
  const TensorType &dt = b.inType(0), &it = b.inType(1), &o = b.outType();
  int64_t rd = static_cast<int64_t>(dt.rank()), q = static_cast<int64_t>(it.rank());
  int64_t axis = b.op.getInt("axis", 0);
  if (axis < 0) axis += rd;
  std::vector<Var> v = Builder::vars(o.rank());
  // Output Halide dims: data's dims inside the axis, then the indices' dims,
  // then data's dims outside the axis.
  int inner = static_cast<int>(rd - 1 - axis);
  std::vector<Expr> ii;
  for (int64_t h = 0; h < q; ++h) ii.push_back(v[inner + h]);
  Expr n = b.in(0).dim(inner).extent();
  Expr id = checkedIndex(b.op, b.in(1)(ii), n);
  std::vector<Expr> di;
  for (int h = 0; h < inner; ++h) di.push_back(v[h]);
  di.push_back(id);
  for (int64_t h = inner + 1; h < rd; ++h) di.push_back(v[h - 1 + q]);
  Func out("gather");
  out(Builder::exprs(v)) = b.in(0)(di);
  b.schedule = scheduleElementwise(b, out, v, o);
  b.output(out);
  return b.finish();
}

// out[i..., j...] = data[batch..., indices[i..., :], j...]: the output's
// Halide dims are data's trailing (copied) dims, then the indices' dims but
// the tuple dim; the first batch_dims of those are data's batch dims too.
std::optional<HalideKernel> gatherNdKernel(Builder &b) {
  const TensorType &dt = b.inType(0), &it = b.inType(1), &o = b.outType();
  int64_t r = static_cast<int64_t>(dt.rank()), q = static_cast<int64_t>(it.rank());
  int64_t bd = b.op.getInt("batch_dims", 0), m = staticExtent(it, q - 1);
  if (m < 1) throw KernelUnsupported("the index tuple length (the indices' last dim) must be static");
  int64_t trailing = r - bd - m, orank = static_cast<int64_t>(o.rank());
  std::vector<Var> v = Builder::vars(o.rank());
  std::vector<Expr> ii(q);  // the tuple's element k at the output's index dims
  for (int64_t h = 1; h < q; ++h) ii[h] = v[trailing + h - 1];
  std::vector<Expr> di(r);
  for (int64_t h = 0; h < trailing; ++h) di[h] = v[h];
  for (int64_t k = 0; k < m; ++k) {
    int h = hdim(r, bd + k);
    ii[0] = static_cast<int>(k);
    di[h] = checkedIndex(b.op, b.in(1)(ii), b.in(0).dim(h).extent());
  }
  for (int64_t a = 0; a < bd; ++a) di[hdim(r, a)] = v[hdim(orank, a)];
  Func out("gather_nd");
  out(Builder::exprs(v)) = b.in(0)(di);
  b.schedule = scheduleElementwise(b, out, v, o);
  b.output(out);
  return b.finish();
}

HalideKernel positionsKernel(Builder &b) {
  Var i("x0");
  Func out("positions");
  out(i) = Halide::cast<int64_t>(i);
  b.schedule = scheduleElementwise(b, out, {i}, b.outType());
  b.output(out);
  return b.finish();
}

}  // namespace etac::codegen::kernels
