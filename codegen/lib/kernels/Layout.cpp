// Data movement by affine index maps: Transpose, Concat and Slice with
// constant bounds. Each output element reads one input element; the common
// elementwise schedule vectorises the innermost output dim.
#include <climits>

#include "Kernels.h"

namespace etac::codegen::kernels {

HalideKernel transposeKernel(Builder &b) {
  const TensorType &t = b.inType(0);
  size_t r = t.rank();
  std::vector<int64_t> perm(r);
  for (size_t a = 0; a < r; ++a) perm[a] = static_cast<int64_t>(r - 1 - a);
  perm = b.op.getInts("perm", perm);
  std::vector<Var> v = Builder::vars(r);
  std::vector<Expr> idx(r);
  // Output axis a reads input axis perm[a].
  for (size_t a = 0; a < r; ++a) idx[hdim(r, perm[a])] = v[hdim(r, a)];
  Func out("transpose");
  out(Builder::exprs(v)) = b.in(0)(idx);
  b.schedule = scheduleElementwise(b, out, v, b.outType());
  b.output(out);
  return b.finish();
}

HalideKernel concatKernel(Builder &b) {
  const TensorType &o = b.outType();
  size_t r = o.rank();
  int64_t axis = b.op.getInt("axis");
  if (axis < 0) axis += static_cast<int64_t>(r);
  int h = hdim(r, axis);
  std::vector<Var> v = Builder::vars(r);
  // The last part is the fallback; earlier ones are selected by offset.
  Expr off = 0, value;
  std::vector<std::pair<Expr, Expr>> parts;
  for (size_t i = 0; i < b.op.inputs.size(); ++i) {
    if (staticExtent(b.inType(i), axis) == 0)
      continue;  // empty: nothing to read (nor any element to clamp to)
    Expr e = b.in(i).dim(h).extent();
    std::vector<Expr> idx = Builder::exprs(v);
    idx[h] = Halide::clamp(v[h] - off, 0, Halide::max(e - 1, 0));
    parts.push_back({v[h] < off + e, b.in(i)(idx)});
    off = off + e;
  }
  if (parts.empty())
    parts.push_back({Halide::Internal::const_true(), Halide::Internal::make_zero(halideType(o.dtype))});
  value = parts.back().second;
  for (size_t i = parts.size() - 1; i-- > 0;) value = Halide::select(parts[i].first, parts[i].second, value);
  Func out("concat");
  out(Builder::exprs(v)) = value;
  b.schedule = scheduleElementwise(b, out, v, o);
  b.output(out);
  return b.finish();
}

std::optional<HalideKernel> sliceKernel(Builder &b) {
  const Op &op = b.op;
  const TensorType &t = b.inType(0);
  int64_t r = static_cast<int64_t>(t.rank());
  std::vector<int64_t> starts, ends, axes, steps;
  for (size_t i = 1; i < op.inputs.size(); ++i) {
    if (!b.has(i)) continue;
    const Tensor *c = constantOperand(op, i);
    if (!c) return std::nullopt;  // bounds computed at run time
    (i == 1 ? starts : i == 2 ? ends : i == 3 ? axes : steps) = c->toInts();
  }
  if (axes.empty())
    for (size_t a = 0; a < starts.size(); ++a) axes.push_back(static_cast<int64_t>(a));
  if (steps.empty()) steps.assign(starts.size(), 1);
  std::vector<Var> v = Builder::vars(t.rank());
  std::vector<Expr> idx = Builder::exprs(v);
  for (size_t i = 0; i < axes.size(); ++i) {
    int64_t a = axes[i] < 0 ? axes[i] + r : axes[i];
    int h = hdim(t.rank(), a);
    if (steps[i] == 0) return std::nullopt;
    // ONNX start: negative counts from the end, then clamped into the dim
    // ([0, dim] going forward, [0, dim-1] going backward), at run time since
    // the dim may be symbolic.
    int64_t s = std::clamp<int64_t>(starts[i], INT_MIN / 2, INT_MAX / 2);
    Expr dim = b.in(0).dim(h).extent(), start = Expr(static_cast<int>(s));
    if (s < 0) start = start + dim;
    start = steps[i] > 0 ? Halide::clamp(start, 0, dim) : Halide::clamp(start, 0, dim - 1);
    idx[h] = start + v[h] * static_cast<int>(steps[i]);
  }
  Func out("slice");
  out(Builder::exprs(v)) = b.in(0)(idx);
  b.schedule = scheduleElementwise(b, out, v, b.outType());
  b.output(out);
  return b.finish();
}

}  // namespace etac::codegen::kernels
