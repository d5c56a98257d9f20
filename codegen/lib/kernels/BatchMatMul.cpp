// MatMul with numpy semantics (1-D operands, batch dims broadcast against
// each other) and Gemm: the products that are not Linear layers, e.g. the
// QK^T and PV products of an attention the fusions did not form. One
// accumulator per vector of outputs over an RDom of K; the output is
// vectorised along N and parallel over the rest. Linear (MatMul.cpp) is the
// fast path for a product with constant 2-D weights.
#include "Kernels.h"

namespace etac::codegen::kernels {

namespace {

using Halide::Internal::make_const;
using Halide::Internal::make_zero;

// Batch halide dims of an operand of IR type `t` with `mat` matrix dims,
// read at the output's batch vars (from `first` on), broadcasting unit dims.
void batchIndex(std::vector<Expr> &idx, const TensorType &t, size_t mat, const TensorType &o,
                const std::vector<Var> &v, size_t first) {
  size_t r = t.rank();
  for (size_t j = 0; j + mat < r; ++j) {  // j-th batch dim from the innermost
    int64_t axis = int64_t(r - mat - 1 - j), oaxis = int64_t(o.rank()) - int64_t(first) - 1 - int64_t(j);
    bool unit = staticExtent(t, axis) == 1 && (oaxis < 0 || staticExtent(o, oaxis) != 1);
    idx.push_back(unit ? Expr(0) : Expr(v.at(first + j)));
  }
}

HalideKernel finishProduct(Builder &b, Func acc, Func out, const std::vector<Var> &v) {
  const TensorType &o = b.outType();
  b.schedule = scheduleElementwise(b, out, v, o);
  if (o.rank() > 0 && b.manual()) {
    int64_t inner = staticExtent(o, o.rank() - 1);
    int vw = inner >= 0 && inner < b.vec() ? static_cast<int>(std::max<int64_t>(inner, 1)) : b.vec();
    acc.compute_at(out, v[0]);
    acc.vectorize(v[0], vw, Halide::TailStrategy::GuardWithIf);
    acc.update().vectorize(v[0], vw, Halide::TailStrategy::GuardWithIf);
    b.schedule += "; K accumulated per output vector";
  }
  b.output(out);
  return b.finish();
}

std::optional<HalideKernel> matMulKernel(Builder &b) {
  const TensorType &at = b.inType(0), &bt = b.inType(1), &o = b.outType();
  size_t ra = at.rank(), rb = bt.rank();
  std::vector<Var> v = Builder::vars(o.rank());
  size_t next = 0;
  Expr n, m;
  if (rb >= 2) n = v[next++];
  if (ra >= 2) m = v[next++];
  RDom r(0, b.in(0).dim(0).extent(), "k");
  std::vector<Expr> ia{r.x}, ib;
  if (ra >= 2) {
    ia.push_back(m);
    batchIndex(ia, at, 2, o, v, next);
  }
  if (rb >= 2) {
    ib = {n, r.x};
    batchIndex(ib, bt, 2, o, v, next);
  } else {
    ib = {r.x};
  }
  Func acc("matmul_acc");
  std::vector<Expr> ve = Builder::exprs(v);
  Halide::Type t = halideType(o.dtype);
  acc(ve) = make_zero(t);
  acc(ve) += b.in(0)(ia)*b.in(1)(ib);
  Func out("matmul");
  out(ve) = acc(ve);
  return finishProduct(b, acc, out, v);
}

// Y = alpha * A' B' + beta * C, A' and B' optionally transposed, C
// broadcast to [M, N].
std::optional<HalideKernel> gemmKernel(Builder &b) {
  const Op &op = b.op;
  const TensorType &o = b.outType();
  bool ta = op.getInt("transA", 0) != 0, tb = op.getInt("transB", 0) != 0;
  double alpha = op.getFloat("alpha", 1.0), beta = op.getFloat("beta", 1.0);
  std::vector<Var> v = Builder::vars(2);
  Expr n = v[0], m = v[1];
  Expr kExtent = b.in(0).dim(ta ? 1 : 0).extent();
  RDom r(0, kExtent, "k");
  std::vector<Expr> ia = ta ? std::vector<Expr>{m, r.x} : std::vector<Expr>{r.x, m};
  std::vector<Expr> ib = tb ? std::vector<Expr>{r.x, n} : std::vector<Expr>{n, r.x};
  Halide::Type t = halideType(o.dtype);
  Func acc("gemm_acc");
  acc(n, m) = make_zero(t);
  acc(n, m) += b.in(0)(ia)*b.in(1)(ib);
  Expr y = acc(n, m);
  if (alpha != 1.0) y = make_const(t, alpha) * y;
  if (b.has(2)) {
    const TensorType &ct = b.inType(2);
    std::vector<Expr> ic;
    for (size_t h = 0; h < ct.rank(); ++h) {
      bool unit = staticExtent(ct, hdim(ct.rank(), h)) == 1 && staticExtent(o, hdim(2, h)) != 1;
      ic.push_back(unit ? Expr(0) : Expr(v[h]));
    }
    Expr c = b.in(2)(ic);
    y = y + (beta != 1.0 ? make_const(t, beta) * c : c);
  }
  Func out("gemm");
  out(n, m) = y;
  return finishProduct(b, acc, out, v);
}

}  // namespace

void addBatchMatMulKernels(KernelTable &t) {
  t["MatMul"] = {matMulKernel};
  t["Gemm"] = {gemmKernel};
}

}  // namespace etac::codegen::kernels
