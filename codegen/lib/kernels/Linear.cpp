// Linear(x[..., K], W[K, N], b?[N], r?): the weights arrive as a buffer (the
// generated library maps them from its weights file), their shape is static.
// The epilogue (fuse-epilogue) is applied to each output block as it leaves
// the registers: the activation, then the residual r read at the block.
// A constant W (every weight of a model) is packed into column panels at
// compile time; a W computed at run time is read in place.
#include "Kernels.h"
#include "MatMul.h"

namespace etac::codegen::kernels {

HalideKernel linearKernel(Builder &b) {
  const TensorType &xt = b.inType(0), &wt = b.inType(1);
  int64_t k = staticExtent(wt, 0), n = staticExtent(wt, 1);
  if (k < 0 || n < 0) throw Error(b.op.describe() + ": the weight shape must be static, got " + wt.str());
  int64_t rows = staticRows(xt);
  Tiles t = matmulTiles(b, "", n, rows, k, k);
  t.packed = b.isConstant(1);
  useBf16(b, t, k);

  std::vector<Var> v = Builder::vars(xt.rank());
  Func x = clampedRows(b.in(0), xt, "x_rows", b.manual() ? wholeBlocks(xt, b.in(0), t.mr) : Expr());
  Func a = t.bf16 ? bf16Rows(x, "x_bf16") : x;
  Var kk("k"), nn("n");
  Func bias;
  if (b.has(2)) {
    bias = Func("bias");
    // Packed blocks run over whole panels: columns past N read the last bias.
    bias(nn) = b.in(2)(t.packed ? Halide::min(nn, static_cast<int>(n) - 1) : Expr(nn));
  }
  Halide::LoopLevel tile;  // one output block, bound once out is scheduled
  Func acc;                // the output block's accumulators
  Func out("linear");
  auto epilogue = [&](Expr e) {
    e = activation(b.op, e);
    return b.has(3) ? e + b.in(3)(Builder::exprs(v)) : e;
  };
  std::string how;
  ActivationRows rowsA;
  if (t.packed) {
    rowsA = activationRows(b, "", a, k, t.bf16 ? 2 : 4);
    ImageParam wp = packedPanels(b, 1, t);
    acc = packedBlock("acc", rowsA.rows, wp, static_cast<int>(k), bias, t, tile);
    out(Builder::exprs(v)) = epilogue(acc(v[0] % t.nr, v[0] / t.nr, flatRow(v, b.in(0), xt)));
    std::string nr = std::to_string(t.nr);
    how = (t.pairs  ? "bf16 weights packed in k-pairs [N/" + nr + "][K/2][" + nr + "][2] (vdpbf16ps), "
           : t.bf16 ? "bf16 weights packed [N/" + nr + "][K][" + nr + "] (widened to f32), "
                    : "weights packed [N/" + nr + "][K][" + nr + "], ") +
          (t.panel ? "L2 panels of " + std::to_string(t.panel * t.nr) + " columns outside the row tiles, "
                   : std::string("one panel, "));
  } else {
    Func w("w");
    w(nn, kk) = b.in(1)(nn, kk);
    acc = registerBlock("acc", x, w, static_cast<int>(k), bias, t, tile);
    out(Builder::exprs(v)) = epilogue(acc(v[0], flatRow(v, b.in(0), xt)));
    how = "weights in place, ";
  }
  if (b.manual()) {
    RowLoops loops = scheduleRowsOut(out, v, xt, t, b.in(0));
    tile.set(loops.block);
    boundBlockRows(acc, loops, t);
    // The activations rounded (and padded) once per task, not per block.
    if (rowsA.copy.defined())
      rowsA.schedule(loops.tile, t.v);
    else if (t.bf16)
      a.compute_at(loops.tile).vectorize(a.args()[0], t.v, Halide::TailStrategy::GuardWithIf);
  }
  b.output(out);
  b.schedule = how + "register block " + std::to_string(t.nr) + "x" + std::to_string(t.mr) +
               " (cols x rows)" +
               (rowsA.copy.defined() ? ", rows copied per task one cache line apart" : "") + ", vector " +
               std::to_string(t.v) + ", K=" + std::to_string(k) +
               (t.ku > 1 ? " unrolled by " + std::to_string(t.ku) : "") + ", " + parallelText(t) +
               (b.op.getString("activation", "").empty()
                    ? ""
                    : ", " + b.op.getString("activation", "") + " on the output block (epilogue)") +
               (b.has(3) ? ", residual added to the output block" : "");
  return b.finish();
}

}  // namespace etac::codegen::kernels
