// Conv of any spatial rank (1-D, 2-D, 3-D, ...) and any group count
// (depthwise included), for what the 2-D group-1 kernel (Conv.cpp) does not
// take: the direct sum over the group's input channels and the window, taps
// in the padding skipped (reads clamped into the input), the geometry from
// windowOutputDims as everywhere else. Output channel m reads group m / (M/G).
#include "Kernels.h"
#include "etac/ir/Window.h"

namespace etac::codegen::kernels {

using Halide::Internal::make_zero;

std::optional<HalideKernel> convGeneralKernel(Builder &b) {
  const Op &op = b.op;
  const TensorType &xt = b.inType(0), &wt = b.inType(1);
  size_t r = xt.rank();
  if (r < 3 || wt.rank() != r) throw KernelUnsupported("expects X [N, C, spatial...] and W of the same rank");
  size_t n = r - 2;
  int64_t group = op.getInt("group", 1), m = staticExtent(wt, 0), cg = staticExtent(wt, 1);
  std::vector<int64_t> kernel;
  for (size_t a = 2; a < r; ++a) kernel.push_back(staticExtent(wt, a));
  for (int64_t e : kernel)
    if (e < 1) throw KernelUnsupported("the weight shape must be static");
  if (m < 1 || cg < 1 || m % group) throw KernelUnsupported("the weight shape must be static");
  auto [pads, strides, dil] = windowGeometry(op, xt, kernel);

  ImageParam x = b.in(0), w = b.in(1);
  std::vector<Var> v = Builder::vars(r);
  std::vector<Expr> ve = Builder::exprs(v);
  // r[0]: the group's input channel; r[1 + h]: the window along Halide dim h.
  Halide::Region ranges = {{0, static_cast<int>(cg)}};
  for (size_t h = 0; h < n; ++h) ranges.emplace_back(0, static_cast<int>(kernel[n - 1 - h]));
  RDom k(ranges, "k");
  Expr oc = v[n], g = oc / static_cast<int>(m / group);
  std::vector<Expr> xi(r), wi(r);
  Expr inside = Halide::Internal::const_true();
  for (size_t h = 0; h < n; ++h) {
    size_t j = n - 1 - h;
    Expr ext = x.dim(static_cast<int>(h)).extent();
    Expr at =
        v[h] * static_cast<int>(strides[j]) - static_cast<int>(pads[j]) + k[1 + h] * static_cast<int>(dil[j]);
    inside = inside && at >= 0 && at < ext;
    xi[h] = Halide::clamp(at, 0, ext - 1);
    wi[h] = k[1 + h];
  }
  xi[n] = g * static_cast<int>(cg) + k[0];
  xi[n + 1] = v[n + 1];
  wi[n] = k[0];
  wi[n + 1] = oc;
  Halide::Type t = halideType(xt.dtype);
  Func acc("conv_acc"), out("conv");
  acc(ve) = b.has(2) ? b.in(2)(oc) : make_zero(t);
  acc(ve) += Halide::select(inside, x(xi) * w(wi), make_zero(t));
  out(ve) = acc(ve);
  b.schedule =
      scheduleElementwise(b, out, v, b.outType()) + "; direct sum over the group's channels and window";
  scheduleAccumulator(b, acc, out, v, b.outType());
  b.output(out);
  return b.finish();
}

}  // namespace etac::codegen::kernels
