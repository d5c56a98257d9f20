// SwiGLU(x, Wg, Wu, Wd) = Linear(SiLU(x Wg) * (x Wu), Wd) as one kernel of two
// cache-blocked matrix products: the hidden activations h[rows, F] (gate and
// up register blocks side by side over the same rows, SiLU and the product
// applied as they leave the registers), then the down projection from h.
// Fusing per row tile instead would stream all three weight matrices from
// memory once per tile of mr rows; h is rows x F floats, small next to them.
// Constant weights are packed into column panels at compile time.
#include "Kernels.h"
#include "MatMul.h"

namespace etac::codegen::kernels {

HalideKernel swiGluKernel(Builder &b) {
  const TensorType &xt = b.inType(0);
  int64_t k = staticExtent(b.inType(1), 0), f = staticExtent(b.inType(1), 1),
          n = staticExtent(b.inType(3), 1);
  if (k < 0 || f < 0 || n < 0) throw Error(b.op.describe() + ": the weight shapes must be static");
  int64_t rows = staticRows(xt);
  // The hidden product's knobs are h_*: its panels hold gate and up weights (2K rows).
  Tiles tn = matmulTiles(b, "", n, rows, f, f), th = matmulTiles(b, "h_", f, rows, k, 2 * k);
  bool packed = b.isConstant(1) && b.isConstant(2) && b.isConstant(3);
  tn.packed = th.packed = packed;
  // The down product's output tiles use panels only over packed weights
  // (scheduleRowsOut); the hidden product's loops are SwiGLU's own.
  tn.panelTasks = tn.panelTasks && packed;
  useBf16(b, th, k);
  useBf16(b, tn, f);

  Var kk("k"), nn("n"), m("m"), j("j"), q("p");
  // With at least as many rows as both products' blocks (a dynamic count:
  // the specialisations below), h is computed over exactly the rows and x is
  // read unclamped (clampedRows). This condition implies the output's own
  // (wholeBlocks at the down blocks' mr): fusing short row dims stops at the
  // first dynamic one for either height, so both count the same rows, and
  // the down blocks then read no row of h past the end.
  Expr whole = b.manual() ? wholeBlocks(xt, b.in(0), std::max(th.mr, tn.mr)) : Expr();
  Func x = clampedRows(b.in(0), xt, "x_rows", whole);
  Func a = th.bf16 ? bf16Rows(x, "x_bf16") : x;
  Func wg("wg"), wu("wu"), wd("wd");
  if (packed) {
    wg = packedPanels(b, 1, th);
    wu = packedPanels(b, 2, th);
    wd = packedPanels(b, 3, tn);
  } else {
    wg = panelView(b.in(1), f, th.nr, "wg");
    wu = panelView(b.in(2), f, th.nr, "wu");
    wd = panelView(b.in(3), n, tn.nr, "wd");
  }
  Halide::LoopLevel hTile, outTile;  // bound once the loops exist
  ActivationRows rowsA = activationRows(b, "h_", a, k, th.bf16 ? 2 : 4);
  Func gate = packedBlock("gate", rowsA.rows, wg, static_cast<int>(k), Func(), th, hTile);
  Func up = packedBlock("up", rowsA.rows, wu, static_cast<int>(k), Func(), th, hTile);
  Func h("hidden");
  Expr g = gate(nn % th.nr, nn / th.nr, m);
  Expr hv = g / (1.f + Halide::exp(-g)) * up(nn % th.nr, nn / th.nr, m);
  // bf16: h is the down product's activation, rounded as it is stored.
  h(nn, m) = tn.bf16 ? Halide::cast(Halide::BFloat(16), hv) : hv;
  Func down = packedBlock("down", h, wd, static_cast<int>(f), Func(), tn, outTile);

  std::vector<Var> v = Builder::vars(xt.rank());
  Func out("swiglu");
  Expr y = down(v[0] % tn.nr, v[0] / tn.nr, flatRow(v, b.in(0), xt));
  // The residual (fuse-epilogue), added to each output block.
  out(Builder::exprs(v)) = b.has(4) ? y + b.in(4)(Builder::exprs(v)) : y;
  if (!b.manual()) {
    b.output(out);
    return b.finish();
  }
  RowLoops loops = scheduleRowsOut(out, v, xt, tn, b.in(0));
  outTile.set(loops.block);
  boundBlockRows(down, loops, tn);

  // h over all rows at once and all F columns, the columns rounded up to
  // whole tiles (the down blocks read only the first F columns) and in L2
  // panels outside the parallel row tiles; the rows in whole tiles shifted
  // inwards where `whole` holds, else rounded up (x clamps the rows past the
  // end).
  Var pn("pn"), fIn("f_in"), fo("fo"), fi("fi"), mo("mo"), mi("mi");
  h.compute_root();
  Halide::LoopLevel hTask;
  auto tile = [&](Halide::Stage s, Halide::TailStrategy rowTail) {
    auto up_ = Halide::TailStrategy::RoundUp;
    if (th.panel)
      s.split(nn, pn, fIn, th.panel * th.nr, up_).split(fIn, fo, fi, th.nr, up_);
    else
      s.split(nn, fo, fi, th.nr, up_);
    s.split(m, mo, mi, th.mr, rowTail);
    s.vectorize(fi, th.v);
    if (th.panel && th.panelTasks) {
      s.reorder(fi, mi, fo, mo, pn);
      parallelTasks(s, pn, th.group);
      hTask = Halide::LoopLevel(h, mo);
    } else if (th.panel) {
      Var tp("tiles_panels");
      s.reorder(fi, mi, fo, mo, pn).fuse(mo, pn, tp);
      hTask = Halide::LoopLevel(h, parallelTasks(s, tp, th.group));
    } else {
      s.reorder(fi, mi, fo, mo);
      hTask = Halide::LoopLevel(h, parallelTasks(s, mo, th.group));
    }
  };
  // Whole row tiles (shifted inwards) where the rows allow, else rounded up
  // past the end (x clamped).
  if (whole.defined()) tile(h.specialize(whole), Halide::TailStrategy::ShiftInwards);
  tile(h, Halide::TailStrategy::RoundUp);
  // The activations rounded (and padded) once per task, not per block.
  if (rowsA.copy.defined())
    rowsA.schedule(hTask, th.v);
  else if (th.bf16)
    a.compute_at(hTask).vectorize(a.args()[0], th.v, Halide::TailStrategy::GuardWithIf);
  hTile.set(Halide::LoopLevel(h, fo));
  b.output(out);
  auto blocks = [](const Tiles &t) { return std::to_string(t.nr) + "x" + std::to_string(t.mr); };
  auto panelText = [](const Tiles &t) {
    return t.panel ? ", L2 panels of " + std::to_string(t.panel * t.nr) + " columns" : std::string();
  };
  auto precision = [](const Tiles &t) {
    return t.pairs  ? std::string(" (bf16 k-pairs, vdpbf16ps)")
           : t.bf16 ? std::string(" (bf16, widened)")
                    : "";
  };
  b.schedule = std::string(packed ? "weights packed in column panels; " : "weights in place; ") +
               "h = SiLU(x Wg) * (x Wu) [rows, " + std::to_string(f) + "]" + (tn.bf16 ? " bf16" : "") +
               " with gate/up register blocks " + blocks(th) + panelText(th) + precision(th) +
               (th.panelTasks ? ", panels parallel" : "") + claimText(th.group) +
               (rowsA.copy.defined() ? " (x rows copied per task one cache line apart)" : "") +
               ", then h Wd with register blocks " + blocks(tn) + panelText(tn) + precision(tn) +
               (b.has(4) ? ", residual added to the output block" : "") + "; " + parallelText(tn);
  return b.finish();
}

}  // namespace etac::codegen::kernels
