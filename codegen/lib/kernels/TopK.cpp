// TopK along one axis (largest or smallest; K from the result type, i.e. a
// constant input) by ranking: each element's rank is how many elements of its
// lane come before it in the order (value first, NaN above every number, ties
// to the lower index, as ONNX and the reference say), which is a permutation
// of 0..n-1; result position p takes the element of rank p. The results are
// therefore sorted (what sorted=1 asks and sorted=0 allows). O(n^2) per lane:
// meant for the short axes of exported models, not for sorting long ones.
#include "Kernels.h"

namespace etac::codegen::kernels {

namespace {

std::optional<HalideKernel> topKKernel(Builder &b) {
  const Op &op = b.op;
  const TensorType &xt = b.inType(0), &o = b.outType();
  int64_t r = static_cast<int64_t>(xt.rank());
  if (r == 0) throw KernelUnsupported("the input must not be a scalar");
  int64_t axis = op.getInt("axis", -1);
  if (axis < 0) axis += r;
  int h = hdim(r, axis);
  if (staticExtent(o, axis) < 0) throw KernelUnsupported("K must be a constant");
  bool largest = op.getInt("largest", 1) != 0;
  ImageParam x = b.in(0);
  std::vector<Var> v = Builder::vars(r);
  std::vector<Expr> ve = Builder::exprs(v);
  Expr n = x.dim(h).extent();
  auto along = [&](Expr i) {
    std::vector<Expr> idx = ve;
    idx[h] = i;
    return idx;
  };
  // a comes before b (a, b the values, ia, ib their positions).
  auto before = [&](Expr a, Expr bv, Expr ia, Expr ib) {
    Expr greater, less;
    if (a.type().is_float()) {
      Expr na = Halide::is_nan(a), nb = Halide::is_nan(bv);
      greater = Halide::select(na || nb, !nb, a > bv);  // NaN above every number
      less = Halide::select(na || nb, !na, a < bv);
    } else {
      greater = a > bv;
      less = a < bv;
    }
    Expr strictly = largest ? greater : less, after = largest ? less : greater;
    return strictly || (!after && ia < ib);
  };
  RDom j(0, n, "j");
  Func rank("topk_rank");
  rank(ve) = 0;
  rank(ve) += Halide::select(before(x(along(j.x)), x(ve), j.x, v[h]), 1, 0);
  // The position of the element of rank p (exactly one has it).
  RDom i(0, n, "i");
  Func pick("topk_pick");
  pick(ve) = 0;
  pick(ve) += Halide::select(rank(along(i.x)) == v[h], i.x, 0);
  Func values("topk_values"), indices("topk_indices");
  values(ve) = x(along(Halide::clamp(pick(ve), 0, n - 1)));
  indices(ve) = Halide::cast<int64_t>(pick(ve));
  if (b.manual()) {
    rank.compute_root();
    pick.compute_root();
    b.schedule = "ranks of every element, then the element of each rank, at root";
  }
  b.output(values);
  b.output(indices);
  return b.finish();
}

}  // namespace

void addTopKKernels(KernelTable &t) {
  t["TopK"] = {topKKernel};
}

}  // namespace etac::codegen::kernels
