// Conv (2-D, group 1; any pads, strides, dilations and auto_pad). A patch
// embedding (kernel = stride, no padding or dilation, constant filters,
// static shapes: the ViT's) is a matrix product, each output pixel the dot
// product of one patch (C kh kw values) with each filter: it runs as
// Linear's register-blocked product over the filters packed in column
// panels (bf16 with --precision bf16), the patches gathered per task, and
// the [pixels, O] result transposed to [N, O, Ho, Wo]. Any other
// convolution: per image, an accumulator over output positions with the
// output channels innermost, so each step is a vector FMA of a broadcast
// input pixel and a contiguous row of the transposed weights.
#include <algorithm>

#include "Kernels.h"
#include "MatMul.h"
#include "etac/ir/Window.h"

namespace etac::codegen::kernels {

namespace {

HalideKernel patchEmbedding(Builder &b, int64_t o, int64_t c, int64_t kh, int64_t kw) {
  const TensorType &yt = b.outType();
  int64_t n = staticExtent(yt, 0), ho = staticExtent(yt, 2), wo = staticExtent(yt, 3);
  int64_t k = c * kh * kw, rows = n * ho * wo;
  Tiles t = matmulTiles(b, "", o, rows, k, k);
  t.packed = true;
  useBf16(b, t, k);
  ImageParam x = b.in(0);
  Var kk("k"), m("m"), col("col"), ox("ox"), oy("oy"), oc("oc"), nn("n");
  // Patch row m = (image, oy, ox), element kk = (ci, ky, kx); rows past the
  // end (blocks are rounded up to mr rows) read the last one.
  Func patches("patches");
  Expr row = Halide::min(m, static_cast<int>(rows - 1));
  Expr px = row % static_cast<int>(wo), py = row / static_cast<int>(wo) % static_cast<int>(ho),
       img = row / static_cast<int>(wo * ho);
  Expr kx = kk % static_cast<int>(kw), ky = kk / static_cast<int>(kw) % static_cast<int>(kh),
       ci = kk / static_cast<int>(kw * kh);
  patches(kk, m) = x(px * static_cast<int>(kw) + kx, py * static_cast<int>(kh) + ky, ci, img);
  Func a = t.bf16 ? bf16Rows(patches, "patches_bf16") : patches;
  // The filters [O, C, kh, kw] as the [C kh kw, O] matrix of the product.
  ImageParam wp =
      packedPanels(b, 1, t, k, o, "filters_", [k](int64_t r, int64_t col) { return col * k + r; });
  Func bias;
  if (b.has(2)) {
    bias = Func("bias");
    bias(col) = b.in(2)(Halide::min(col, static_cast<int>(o) - 1));
  }
  Halide::LoopLevel block;
  Func acc = packedBlock("acc", a, wp, static_cast<int>(k), bias, t, block);
  Func gemm("conv_gemm");  // [pixels, O]
  gemm(col, m) = acc(col % t.nr, col / t.nr, m);
  RowLoops loops = scheduleRowsOut(gemm, {col, m}, TensorType(DType::F32, {Dim(rows), Dim(o)}), t, x);
  block.set(loops.block);
  boundBlockRows(acc, loops, t);
  gemm.compute_root();
  // The task's patches gathered once (and rounded to bf16), not per block;
  // split by the kernel width, each run of kw is a contiguous input row.
  Var kq("kq"), kr("kr");
  a.compute_at(loops.tile).split(kk, kq, kr, static_cast<int>(kw)).vectorize(kr);
  Func out("conv");
  out(ox, oy, oc, nn) = gemm(oc, (nn * static_cast<int>(ho) + oy) * static_cast<int>(wo) + ox);
  Var f("f");
  int vo = std::min<int64_t>(wo, b.vec());
  out.fuse(oc, nn, f).parallel(f, 16).vectorize(ox, vo, Halide::TailStrategy::GuardWithIf);
  b.output(out);
  std::string nr = std::to_string(t.nr);
  b.schedule = std::string("patch embedding as a matrix product [") + std::to_string(rows) + ", " +
               std::to_string(k) + "] x [" + std::to_string(k) + ", " + std::to_string(o) +
               "]: filters packed " +
               (t.pairs  ? "in bf16 k-pairs (vdpbf16ps)"
                : t.bf16 ? "bf16 (widened)"
                         : "in column panels") +
               ", patches gathered per row tile, register block " + nr + "x" + std::to_string(t.mr) + ", " +
               parallelText(t) + ", then transposed to NCHW";
  return b.finish();
}

}  // namespace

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

  const TensorType &yt = b.outType();
  bool staticOut = std::all_of(yt.dims.begin(), yt.dims.end(), [](const Dim &e) { return e.isConstant(); });
  if (!padded && s == std::vector<int64_t>{kh, kw} && d == std::vector<int64_t>{1, 1} && b.isConstant(1) &&
      staticOut && b.manual())
    return patchEmbedding(b, m, c, kh, kw);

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
