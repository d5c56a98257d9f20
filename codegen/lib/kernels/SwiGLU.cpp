// SwiGLU(x, Wg, Wu, Wd) = Linear(SiLU(x Wg) * (x Wu), Wd), fused: per tile of
// mr rows the hidden activations h[mr, F] are computed (gate and up register
// blocks side by side, SiLU and the product applied as they leave the
// registers) and consumed by the down-projection blocks of the same rows,
// so the [rows, F] hidden tensor never goes to memory.
#include "Kernels.h"
#include "MatMul.h"

namespace etac::codegen::kernels {

Kernel swiGluKernel(Builder &b) {
  const TensorType &xt = b.inType(0);
  int64_t k = staticExtent(b.inType(1), 0), f = staticExtent(b.inType(1), 1), n = staticExtent(b.inType(3), 1);
  if (k < 0 || f < 0 || n < 0) throw Error(b.op.describe() + ": the weight shapes must be static");
  int64_t rows = staticRows(xt);
  Tiles tn = matmulTiles(n, rows, b.family(), b.vec()), th = matmulTiles(f, rows, b.family(), b.vec());
  th.mr = tn.mr;  // h is made in the row tiles of the output

  Var kk("k"), nn("n"), m("m");
  Func x = clampedRows(b.in(0), xt, "x_rows");
  Func wg("wg"), wu("wu"), wd("wd");
  wg(nn, kk) = b.in(1)(nn, kk);
  wu(nn, kk) = b.in(2)(nn, kk);
  wd(nn, kk) = b.in(3)(nn, kk);
  Halide::LoopLevel hTile, outTile;  // bound once the loops exist
  Func gate = registerBlock("gate", x, wg, static_cast<int>(k), Func(), th, hTile);
  Func up = registerBlock("up", x, wu, static_cast<int>(k), Func(), th, hTile);
  Func h("hidden");
  Expr g = gate(nn, m);
  h(nn, m) = g / (1.f + Halide::exp(-g)) * up(nn, m);
  Func down = registerBlock("down", h, wd, static_cast<int>(f), Func(), tn, outTile);

  std::vector<Var> v = Builder::vars(xt.rank());
  Func out("swiglu");
  out(Builder::exprs(v)) = down(v[0], flatRow(v, b.in(0), xt));
  RowLoops loops = scheduleRowsOut(out, v, xt, tn, b.in(0));
  outTile.set(loops.block);
  h.compute_at(loops.rowTile);
  Var fo("fo"), fi("fi");
  h.split(nn, fo, fi, th.nr, Halide::TailStrategy::ShiftInwards).reorder(fi, m, fo).vectorize(fi, th.v);
  hTile.set(Halide::LoopLevel(h, fo));
  b.output(out);
  b.schedule = "fused: per " + std::to_string(tn.mr) + "-row tile, gate/up register blocks " + std::to_string(th.nr) +
               "x" + std::to_string(th.mr) + " -> SiLU*up into an [mr, " + std::to_string(f) +
               "] tile, down register blocks " + std::to_string(tn.nr) + "x" + std::to_string(tn.mr) +
               "; row tiles parallel";
  return b.finish();
}

}  // namespace etac::codegen::kernels
