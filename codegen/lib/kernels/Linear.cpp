// Linear(x[..., K], W[K, N], b?[N]): the weights arrive as a buffer (the
// generated library maps them from its weights file), their shape is static.
#include "Kernels.h"
#include "MatMul.h"

namespace etac::codegen::kernels {

Kernel linearKernel(Builder &b) {
  const TensorType &xt = b.inType(0), &wt = b.inType(1);
  int64_t k = staticExtent(wt, 0), n = staticExtent(wt, 1);
  if (k < 0 || n < 0) throw Error(b.op.describe() + ": the weight shape must be static, got " + wt.str());
  int64_t rows = staticRows(xt);
  Tiles t = matmulTiles(n, rows, b.family(), b.vec());

  std::vector<Var> v = Builder::vars(xt.rank());
  Func x = clampedRows(b.in(0), xt, "x_rows");
  Var kk("k"), nn("n");
  Func w("w"), bias;
  w(nn, kk) = b.in(1)(nn, kk);
  if (b.has(2)) {
    bias = Func("bias");
    bias(nn) = b.in(2)(nn);
  }
  Halide::LoopLevel tile;  // one output block, bound once out is scheduled
  Func acc = registerBlock("acc", x, w, static_cast<int>(k), bias, t, tile);
  Func out("linear");
  out(Builder::exprs(v)) = acc(v[0], flatRow(v, b.in(0), xt));
  tile.set(scheduleRowsOut(out, v, xt, t, b.in(0)).block);
  b.output(out);
  b.schedule = "register block " + std::to_string(t.nr) + "x" + std::to_string(t.mr) + " (cols x rows), vector " +
               std::to_string(t.v) + ", K=" + std::to_string(k) + (k % 4 == 0 ? " unrolled by 4" : "") +
               ", row tiles parallel";
  return b.finish();
}

}  // namespace etac::codegen::kernels
