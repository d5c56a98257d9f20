// Conv (2-D, group 1; any pads, strides, dilations and auto_pad; the ViT
// patch embedding has kernel = stride and no padding): per image, an
// accumulator over output positions with the output channels innermost, so
// each step is a vector FMA of a broadcast input pixel and a contiguous row of
// the transposed weights.
#include <algorithm>

#include "Kernels.h"
#include "etac/ir/Window.h"

namespace etac::codegen::kernels {

HalideKernel convKernel(Builder &b) {
  const Op &op = b.op;
  const TensorType &xt = b.inType(0), &wt = b.inType(1);
  if (xt.rank() != 4 || op.getInt("group", 1) != 1)
    throw KernelUnsupported("the kernel handles 2-D convolutions with group 1");
  int64_t m = staticExtent(wt, 0), c = staticExtent(wt, 1), kh = staticExtent(wt, 2),
          kw = staticExtent(wt, 3);
  if (m < 0 || c < 0 || kh < 0 || kw < 0) throw KernelUnsupported("the weight shape must be static");
  std::string autoPad = op.getString("auto_pad", "NOTSET");
  std::vector<Dim> in(xt.dims.begin() + 2, xt.dims.end());
  if ((autoPad == "SAME_UPPER" || autoPad == "SAME_LOWER") && !(in[0].isConstant() && in[1].isConstant()))
    throw KernelUnsupported("auto_pad " + autoPad + " needs static spatial dims");
  // The pads applied (auto_pad SAME_* splits them by the input size), as the
  // type function and the evaluator derive them.
  std::vector<int64_t> p;
  ops::windowOutputDims(op, in, {kh, kw}, &p);
  std::vector<int64_t> s = op.getInts("strides", {1, 1}), d = op.getInts("dilations", {1, 1});
  bool padded = std::any_of(p.begin(), p.end(), [](int64_t e) { return e != 0; });

  ImageParam xp = b.in(0), w = b.in(1);
  Func x = padded ? Halide::BoundaryConditions::constant_exterior(xp, 0.f) : Func(xp);
  Var ox("ox"), oy("oy"), oc("oc"), n("n"), kx("kx"), ky("ky"), ci("ci");
  Func wT("w_t");  // weights with the output channel innermost
  wT(oc, kx, ky, ci) = w(kx, ky, ci, oc);
  RDom r(0, static_cast<int>(kw), 0, static_cast<int>(kh), 0, static_cast<int>(c), "r");
  Func acc("conv_acc");
  acc(oc, ox, oy, n) = b.has(2) ? b.in(2)(oc) : Expr(0.f);
  acc(oc, ox, oy, n) +=
      x(ox * int(s[1]) + r.x * int(d[1]) - int(p[1]), oy * int(s[0]) + r.y * int(d[0]) - int(p[0]), r.z, n) *
      wT(oc, r.x, r.y, r.z);
  Func out("conv");
  out(ox, oy, oc, n) = acc(oc, ox, oy, n);

  int vec = b.vec(), vw = m < vec ? static_cast<int>(m) : vec;
  if (!b.manual()) {
    b.output(out);
    return b.finish();
  }
  out.parallel(n);
  acc.compute_at(out, n).vectorize(oc, vw);
  Var oco("oco"), oci("oci");
  acc.update()
      .split(oc, oco, oci, vw, m % vw ? Halide::TailStrategy::GuardWithIf : Halide::TailStrategy::Auto)
      .reorder(oci, oco, r.x, r.y, r.z, ox, oy)
      .vectorize(oci);
  if (m / vw <= 8) acc.update().unroll(oco);
  wT.compute_root().vectorize(oc, vw);
  b.output(out);
  b.schedule =
      "per image (parallel): output channels innermost (vector " + std::to_string(vw) +
      ", unrolled across channels), kernel window and input channels reduced, weights transposed once";
  return b.finish();
}

}  // namespace etac::codegen::kernels
