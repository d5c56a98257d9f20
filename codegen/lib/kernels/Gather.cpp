// Gather (embedding lookup and gather along any axis by i64 indices) and
// Positions. Indices are normalised as ONNX says (negative counts from the
// end) and clamped into range, which also gives Halide a bounded access.
#include "Kernels.h"

namespace etac::codegen::kernels {

Kernel gatherKernel(Builder &b) {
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
  Expr id = Halide::cast<int>(b.in(1)(ii));
  id = Halide::clamp(Halide::select(id < 0, id + n, id), 0, n - 1);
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

Kernel positionsKernel(Builder &b) {
  Var i("x0");
  Func out("positions");
  out(i) = Halide::cast<int64_t>(i);
  b.schedule = scheduleElementwise(b, out, {i}, b.outType());
  b.output(out);
  return b.finish();
}

}  // namespace etac::codegen::kernels
