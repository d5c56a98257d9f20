// MaxPool (optionally with its Indices result) and AveragePool over 1-D, 2-D
// and 3-D windows: one RDom over the window per output element, the taps in
// the padding skipped (their reads clamped into the input, so every access is
// in bounds). The geometry (pads from auto_pad, ceil_mode's output size) is
// windowOutputDims, as the type function and the evaluator use it.
#include <limits>

#include "Kernels.h"
#include "etac/ir/OpKinds.h"
#include "etac/ir/Window.h"

namespace etac::codegen::kernels {

namespace {

using Halide::Internal::make_const;
using Halide::Internal::make_zero;

std::optional<HalideKernel> poolKernel(Builder &b) {
  const Op &op = b.op;
  const TensorType &xt = b.inType(0), &o = b.outType();
  size_t r = xt.rank();
  if (r < 3) throw KernelUnsupported("expects X as [N, C, spatial...], got " + xt.str());
  size_t n = r - 2;
  std::vector<int64_t> kernel = op.getInts("kernel_shape");
  auto [pads, strides, dil] = windowGeometry(op, xt, kernel);
  bool isMax = op.kind == kind::MaxPool, includePad = op.getInt("count_include_pad", 0) != 0;
  bool columnMajor = op.getInt("storage_order", 0) != 0, wantIndices = op.outputs.size() > 1;

  ImageParam x = b.in(0);
  std::vector<Var> v = Builder::vars(r);
  std::vector<Expr> ve = Builder::exprs(v);
  // Halide dim h < n is spatial axis j = n-1-h; the window's r[h] walks it,
  // so the taps go in row-major order (the last spatial axis fastest).
  Halide::Region window;
  for (size_t h = 0; h < n; ++h) window.emplace_back(0, static_cast<int>(kernel[n - 1 - h]));
  RDom k(window, "k");
  std::vector<Expr> idx(r), at(n);
  Expr inside = Halide::Internal::const_true(), counted = Halide::Internal::const_true();
  for (size_t h = 0; h < n; ++h) {
    size_t j = n - 1 - h;
    Expr ext = x.dim(static_cast<int>(h)).extent();
    at[h] = v[h] * static_cast<int>(strides[j]) - static_cast<int>(pads[j]) + k[h] * static_cast<int>(dil[j]);
    inside = inside && at[h] >= 0 && at[h] < ext;
    counted = counted && at[h] < ext + static_cast<int>(pads[j + n]);  // not past the end padding
    idx[h] = Halide::clamp(at[h], 0, ext - 1);
  }
  idx[n] = v[n];
  idx[n + 1] = v[n + 1];
  Expr xv = x(idx);
  Halide::Type t = xv.type();

  Func acc(isMax ? "pool_max" : "pool_sum"), out(isMax ? "maxpool" : "avgpool");
  if (!isMax) {
    acc(ve) = make_zero(t);
    acc(ve) += Halide::select(inside, xv, make_zero(t));
    // Taps counted per output position (the same for every image and channel).
    std::vector<Var> sv(v.begin(), v.begin() + n);
    Func count("pool_count");
    count(Builder::exprs(sv)) = 0;
    count(Builder::exprs(sv)) += Halide::select(includePad ? counted : inside, 1, 0);
    out(ve) = acc(ve) / Halide::cast(t, count(Builder::exprs(sv)));
    b.schedule = scheduleElementwise(b, out, v, o);
    scheduleAccumulator(b, acc, out, v, o);
    if (b.manual()) count.compute_root();
    b.output(out);
    return b.finish();
  }
  if (!wantIndices) {
    acc(ve) = lowest(t);
    acc(ve) = Halide::select(inside, Halide::max(acc(ve), xv), acc(ve));
    out(ve) = acc(ve);
    b.schedule = scheduleElementwise(b, out, v, o);
    scheduleAccumulator(b, acc, out, v, o);
    b.output(out);
    return b.finish();
  }
  // With Indices: the first tap holding the maximum (as the reference), and
  // its offset in the [N, C, spatial...] input, row-major or, with
  // storage_order 1, column-major over the spatial dims.
  Expr rowMajor = Halide::cast<int64_t>(0), colMajor = Halide::cast<int64_t>(0),
       plane = Halide::cast<int64_t>(1);
  for (size_t h = n; h-- > 0;) rowMajor = rowMajor * x.dim(static_cast<int>(h)).extent() + at[h];
  for (size_t h = 0; h < n; ++h) {
    colMajor = colMajor * x.dim(static_cast<int>(h)).extent() + at[h];
    plane = plane * x.dim(static_cast<int>(h)).extent();
  }
  Expr offset = columnMajor ? colMajor : rowMajor;
  acc(ve) = Halide::Tuple(lowest(t), Halide::cast<int64_t>(-1));
  Expr better = inside && (acc(ve)[1] < 0 || xv > acc(ve)[0]);
  acc(ve) = Halide::Tuple(Halide::select(better, xv, acc(ve)[0]), Halide::select(better, offset, acc(ve)[1]));
  Expr channels = x.dim(static_cast<int>(n)).extent();
  Expr base = (Halide::cast<int64_t>(v[n + 1]) * channels + v[n]) * plane;
  Func indices("maxpool_indices");
  out(ve) = acc(ve)[0];
  indices(ve) = base + acc(ve)[1];
  b.schedule = scheduleElementwise(b, out, v, o);
  if (b.manual()) acc.compute_root();  // read by both results; indices then a plain loop
  b.schedule += "; maximum and its offset computed at root";
  b.output(out);
  b.output(indices);
  return b.finish();
}

}  // namespace

void addPoolKernels(KernelTable &t) {
  t["MaxPool"] = {poolKernel};
  t["AveragePool"] = {poolKernel};
}

}  // namespace etac::codegen::kernels
