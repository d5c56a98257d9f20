// Index-map ops beyond Layout.cpp's: Expand, Tile, Pad (constant, edge,
// reflect), Trilu, GatherElements, DepthToSpace/SpaceToDepth; and the
// generators whose values follow from shapes or scalars: Range,
// ConstantOfShape, EyeLike, Shape, Size, OneHot. Scalar operands (Trilu's k,
// Range's start and delta, Pad's fill value) are read from their buffers at
// run time; only what decides a shape must be a constant.
#include <algorithm>

#include "Kernels.h"
#include "etac/ir/OpKinds.h"

namespace etac::codegen::kernels {

namespace {

using Halide::Internal::make_const;
using Halide::Internal::make_zero;

// The one element of a scalar (or one-element) operand.
Expr scalarOf(Builder &b, size_t i) {
  std::vector<Expr> zero(b.inType(i).rank(), Expr(0));
  return b.in(i)(zero);
}

std::optional<HalideKernel> finish(Builder &b, Func out, const std::vector<Var> &v) {
  b.schedule = scheduleElementwise(b, out, v, b.outType());
  b.output(out);
  return b.finish();
}

// Expand: broadcast to the result shape (input dims align from the right).
std::optional<HalideKernel> expandKernel(Builder &b) {
  const TensorType &t = b.inType(0), &o = b.outType();
  std::vector<Var> v = Builder::vars(o.rank());
  std::vector<Expr> idx;
  for (size_t h = 0; h < t.rank(); ++h) {
    int64_t e = staticExtent(t, hdim(t.rank(), h));
    if (e < 0 && t.dims[hdim(t.rank(), h)] != o.dims[hdim(o.rank(), h)])
      throw KernelUnsupported("whether dim " + t.dims[hdim(t.rank(), h)].str() + " of " + t.str() +
                              " broadcasts is known only at run time");
    idx.push_back(e == 1 ? Expr(0) : Expr(v[h]));
  }
  Func out("expand");
  out(Builder::exprs(v)) = b.in(0)(idx);
  return finish(b, out, v);
}

std::optional<HalideKernel> tileKernel(Builder &b) {
  size_t r = b.outType().rank();
  std::vector<Var> v = Builder::vars(r);
  std::vector<Expr> idx;
  for (size_t h = 0; h < r; ++h) idx.push_back(v[h] % Halide::max(b.in(0).dim(h).extent(), 1));
  Func out("tile");
  out(Builder::exprs(v)) = b.in(0)(idx);
  return finish(b, out, v);
}

std::optional<HalideKernel> padKernel(Builder &b) {
  const Op &op = b.op;
  const TensorType &t = b.inType(0);
  size_t r = t.rank();
  const Tensor *pc = constantOperand(op, 1);
  if (!pc) throw KernelUnsupported("the pads are computed at run time");
  if (op.inputs.size() > 3 && op.inputs[3]) throw KernelUnsupported("the axes operand is not supported");
  std::vector<int64_t> pads = pc->toInts();
  std::string mode = op.getString("mode", "constant");
  if (mode != "constant" && mode != "edge" && mode != "reflect") throw KernelUnsupported("mode " + mode);
  std::vector<Var> v = Builder::vars(r);
  std::vector<Expr> idx;
  Expr inside = Halide::Internal::const_true();
  for (size_t h = 0; h < r; ++h) {
    int64_t a = hdim(r, h);
    Expr n = b.in(0).dim(h).extent();
    Expr j = v[h] - static_cast<int>(pads.at(a));
    inside = inside && j >= 0 && j < n;
    if (mode == "reflect") {
      // Reflection without repeating the edge, periodic for wide pads.
      Expr period = Halide::max(2 * (n - 1), 1);
      Expr m = j % period;  // Euclidean: in [0, period)
      j = Halide::select(n == 1, 0, Halide::select(m < n, m, period - m));
    }
    idx.push_back(Halide::clamp(j, 0, Halide::max(n - 1, 0)));
  }
  Expr x = b.in(0)(idx);
  Func out("pad");
  if (mode == "constant") {
    Expr fill = b.has(2) ? scalarOf(b, 2) : make_zero(x.type());
    out(Builder::exprs(v)) = Halide::select(inside, x, fill);
  } else {
    out(Builder::exprs(v)) = x;
  }
  return finish(b, out, v);
}

// Trilu: keeps the upper (j - i >= k) or lower (j - i <= k) triangle of
// every matrix of the last two dims.
std::optional<HalideKernel> triluKernel(Builder &b) {
  size_t r = b.outType().rank();
  std::vector<Var> v = Builder::vars(r);
  Expr k = b.has(1) ? Halide::cast<int>(Halide::clamp(scalarOf(b, 1), -(1 << 30), 1 << 30)) : Expr(0);
  Expr diff = v[0] - v[1];
  bool upper = b.op.getInt("upper", 1) != 0;
  Expr x = b.in(0)(Builder::exprs(v));
  Func out("trilu");
  out(Builder::exprs(v)) = Halide::select(upper ? diff >= k : diff <= k, x, make_zero(x.type()));
  return finish(b, out, v);
}

std::optional<HalideKernel> gatherElementsKernel(Builder &b) {
  size_t r = b.outType().rank();
  int64_t axis = b.op.getInt("axis", 0);
  if (axis < 0) axis += int64_t(r);
  requireIndicesFit(b.op, 1, axis);
  int h = hdim(r, axis);
  std::vector<Var> v = Builder::vars(r);
  Expr n = b.in(0).dim(h).extent();
  std::vector<Expr> idx = Builder::exprs(v);
  idx[h] = checkedIndex(b.op, b.in(1)(Builder::exprs(v)), n);
  Func out("gather_elements");
  out(Builder::exprs(v)) = b.in(0)(idx);
  return finish(b, out, v);
}

std::optional<HalideKernel> depthSpaceKernel(Builder &b) {
  const Op &op = b.op;
  int bs = static_cast<int>(op.getInt("blocksize"));
  bool toSpace = op.kind == kind::DepthToSpace;
  bool dcr = op.getString("mode", "DCR") == "DCR";
  std::vector<Var> v = Builder::vars(4);  // w, h, c, n
  Expr w = v[0], hh = v[1], c = v[2], n = v[3];
  Func out(toSpace ? "depth_to_space" : "space_to_depth");
  if (toSpace) {
    Expr oc = b.outType().dims[1].isConstant() ? Expr(int(b.outType().dims[1].value())) : Expr();
    if (!oc.defined()) throw KernelUnsupported("the channel count must be static");
    Expr bh = hh % bs, bw = w % bs;
    Expr src = dcr ? (bh * bs + bw) * oc + c : c * bs * bs + bh * bs + bw;
    out(v[0], v[1], v[2], v[3]) = b.in(0)(w / bs, hh / bs, src, n);
  } else {
    Expr ic = b.inType(0).dims[1].isConstant() ? Expr(int(b.inType(0).dims[1].value())) : Expr();
    if (!ic.defined()) throw KernelUnsupported("the channel count must be static");
    Expr blk = c / ic, ch = c % ic;
    out(v[0], v[1], v[2], v[3]) = b.in(0)(w * bs + blk % bs, hh * bs + blk / bs, ch, n);
  }
  return finish(b, out, v);
}

// Range: start + i * delta in the operands' type.
std::optional<HalideKernel> rangeKernel(Builder &b) {
  Var i("x0");
  Expr start = scalarOf(b, 0), delta = scalarOf(b, 2);
  Func out("range");
  out(i) = Halide::cast(start.type(), start + Halide::cast(start.type(), i) * delta);
  return finish(b, out, {i});
}

std::optional<HalideKernel> constantOfShapeKernel(Builder &b) {
  const Op &op = b.op;
  Tensor value = op.hasAttr("value") ? op.getTensor("value") : Tensor::scalar(DType::F32, 0);
  std::vector<Var> v = Builder::vars(b.outType().rank());
  Halide::Type t = halideType(value.dtype());
  Func out("constant");
  out(Builder::exprs(v)) =
      isFloat(value.dtype()) ? make_const(t, value.getDouble(0)) : make_const(t, value.getInt(0));
  return finish(b, out, v);
}

std::optional<HalideKernel> eyeLikeKernel(Builder &b) {
  std::vector<Var> v = Builder::vars(2);
  int k = static_cast<int>(b.op.getInt("k", 0));
  Halide::Type t = halideType(b.outType().dtype);
  Func out("eye");
  out(v[0], v[1]) = Halide::select(v[0] == v[1] + k, make_const(t, 1), make_zero(t));
  return finish(b, out, v);
}

// Shape and Size read the input buffer's extents (dynamic dims included).
std::optional<HalideKernel> shapeKernel(Builder &b) {
  const Op &op = b.op;
  int64_t r = static_cast<int64_t>(b.inType(0).rank());
  Var i("x0");
  Func out(op.kind == kind::Shape ? "shape" : "size");
  if (op.kind == kind::Size) {
    Expr n = Halide::cast<int64_t>(1);
    for (int h = 0; h < r; ++h) n = n * Halide::cast<int64_t>(b.in(0).dim(h).extent());
    out() = n;
    b.output(out);
    return b.finish();
  }
  int64_t start = op.getInt("start", 0), end = op.getInt("end", r);
  if (start < 0) start += r;
  if (end < 0) end += r;
  start = std::clamp<int64_t>(start, 0, r);
  end = std::clamp<int64_t>(end, start, r);
  Expr value = Halide::cast<int64_t>(0);
  for (int64_t a = end - 1; a >= start; --a)
    value =
        Halide::select(i == int(a - start), Halide::cast<int64_t>(b.in(0).dim(hdim(r, a)).extent()), value);
  out(i) = value;
  b.output(out);
  return b.finish();
}

std::optional<HalideKernel> oneHotKernel(Builder &b) {
  const TensorType &o = b.outType();
  size_t r = o.rank();
  int64_t axis = b.op.getInt("axis", -1);
  if (axis < 0) axis += int64_t(r);
  int h = hdim(r, axis);
  std::vector<Var> v = Builder::vars(r);
  std::vector<Expr> ii;
  for (size_t d = 0; d < r; ++d)
    if (int(d) != h) ii.push_back(v[d]);
  int64_t d = staticExtent(o, axis);
  if (d < 0) throw KernelUnsupported("the depth must be a constant");
  Expr depth = make_const(Halide::Int(64), d);
  Expr id = Halide::cast<int64_t>(b.in(0)(ii));
  id = Halide::select(id < 0, id + depth, id);
  Expr off = b.in(2)(Expr(0)), on = b.in(2)(Expr(1));
  Func out("one_hot");
  out(Builder::exprs(v)) = Halide::select(id == Halide::cast<int64_t>(v[h]), on, off);
  return finish(b, out, v);
}

}  // namespace

void addMovementKernels(KernelTable &t) {
  t["Expand"] = {expandKernel};
  t["Tile"] = {tileKernel};
  t["Pad"] = {padKernel};
  t["Trilu"] = {triluKernel};
  t["GatherElements"] = {gatherElementsKernel};
  t["DepthToSpace"] = {depthSpaceKernel};
  t["SpaceToDepth"] = {depthSpaceKernel};
  t["Range"] = {rangeKernel};
  t["ConstantOfShape"] = {constantOfShapeKernel};
  t["EyeLike"] = {eyeLikeKernel};
  t["Shape"] = {shapeKernel};
  t["Size"] = {shapeKernel};
  t["OneHot"] = {oneHotKernel};
}

}  // namespace etac::codegen::kernels
