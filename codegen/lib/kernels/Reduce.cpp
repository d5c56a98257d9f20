// Reductions over constant axes (keepdims or not): ReduceSum/Mean/Max/Min/
// Prod/L1/L2/SumSquare/LogSum/LogSumExp as one RDom over the reduced dims;
// ArgMax/ArgMin along one axis; CumSum as a scan; Softmax, LogSoftmax and
// Hardmax along any axis. The output is vectorised where its innermost dim
// is kept (the reduction then runs over whole vectors).
#include <algorithm>
#include <limits>

#include "Kernels.h"
#include "etac/ir/OpKinds.h"

namespace etac::codegen::kernels {

namespace {

using Halide::Internal::make_const;
using Halide::Internal::make_zero;

// The reduced axes of a Reduce* op (normalised, sorted), or nullopt when
// they are computed at run time. `noop` is set when empty axes mean identity.
std::optional<std::vector<int64_t>> reducedAxes(const Builder &b, bool &noop) {
  const Op &op = b.op;
  int64_t rank = static_cast<int64_t>(b.inType(0).rank());
  std::vector<int64_t> axes;
  noop = false;
  if (op.kind.rfind("Global", 0) == 0) {  // GlobalAveragePool / GlobalMaxPool: the spatial dims
    for (int64_t a = 2; a < rank; ++a) axes.push_back(a);
    return axes;
  }
  if (op.kind == kind::ReduceSum || (op.inputs.size() > 1 && op.inputs[1])) {
    if (b.has(1)) {
      const Tensor *c = constantOperand(op, 1);
      if (!c) return std::nullopt;
      axes = c->toInts();
    }
    noop = axes.empty() && op.getInt("noop_with_empty_axes", 0);
  } else {
    axes = op.getInts("axes", {});
  }
  if (axes.empty() && !noop)
    for (int64_t a = 0; a < rank; ++a) axes.push_back(a);
  for (int64_t &a : axes) a = a < 0 ? a + rank : a;
  std::sort(axes.begin(), axes.end());
  axes.erase(std::unique(axes.begin(), axes.end()), axes.end());
  return axes;
}

// The input index of output vars `v` with the reduced axes read from `r`
// (innermost reduced axis first) or, for a single axis, from `at`.
std::vector<Expr> reducedIndex(int64_t rank, const std::vector<int64_t> &axes, bool keep,
                               const std::vector<Var> &v, const std::vector<Expr> &reduced) {
  std::vector<Expr> idx(rank);
  int next = 0, ov = 0;
  for (int64_t a = rank; a-- > 0;) {  // Halide dims, innermost first
    bool isReduced = std::find(axes.begin(), axes.end(), a) != axes.end();
    if (isReduced) {
      idx[hdim(rank, a)] = reduced[next++];
      if (keep) ++ov;
    } else {
      idx[hdim(rank, a)] = v[ov++];
    }
  }
  return idx;
}

std::optional<HalideKernel> reduceKernel(Builder &b) {
  const Op &op = b.op;
  const TensorType &xt = b.inType(0), &o = b.outType();
  int64_t rank = static_cast<int64_t>(xt.rank());
  bool noop = false;
  std::optional<std::vector<int64_t>> axesOr = reducedAxes(b, noop);
  if (!axesOr) throw KernelUnsupported("the reduced axes are computed at run time");
  const std::vector<int64_t> &axes = *axesOr;
  bool keep = op.getInt("keepdims", 1) != 0;
  std::vector<Var> v = Builder::vars(o.rank());
  std::vector<Expr> ve = Builder::exprs(v);
  const std::string kind = op.kind == kind::GlobalAveragePool ? "ReduceMean"
                           : op.kind == kind::GlobalMaxPool   ? "ReduceMax"
                                                              : op.kind;
  if (noop || axes.empty()) {  // nothing reduced: the elementwise part alone
    Expr x = b.in(0)(ve);
    Func out("reduced");
    if (kind == kind::ReduceL1)
      x = Halide::select(x < make_zero(x.type()), -x, x);
    else if (kind == kind::ReduceSumSquare)
      x = x * x;
    else if (kind == kind::ReduceL2)
      x = Halide::sqrt(x * x);
    else if (kind == kind::ReduceLogSum)
      x = Halide::log(x);
    out(ve) = x;
    b.schedule = scheduleElementwise(b, out, v, o);
    b.output(out);
    return b.finish();
  }

  Halide::Region ranges;
  Expr count = 1;
  for (auto it = axes.rbegin(); it != axes.rend(); ++it) {  // innermost first
    Expr e = b.in(0).dim(hdim(rank, *it)).extent();
    ranges.emplace_back(0, e);
    count = count * e;
  }
  RDom r(ranges, "r");
  std::vector<Expr> rv;
  for (int i = 0; i < r.dimensions(); ++i) rv.push_back(r[i]);
  std::vector<Expr> idx = reducedIndex(rank, axes, keep, v, rv);
  Expr x = b.in(0)(idx);
  Halide::Type t = x.type();
  Func acc("reduce");
  Func mx;
  if (kind == kind::ReduceLogSumExp) {
    // Shifted by the maximum against overflow, as the evaluator is not, but
    // equal wherever neither overflows.
    mx = Func("reduce_max");
    mx(ve) = lowest(t);
    mx(ve) = Halide::max(mx(ve), x);
  }
  if (kind == kind::ReduceMax) {
    acc(ve) = lowest(t);
    acc(ve) = Halide::max(acc(ve), x);
  } else if (kind == kind::ReduceMin) {
    acc(ve) = highest(t);
    acc(ve) = Halide::min(acc(ve), x);
  } else if (kind == kind::ReduceProd) {
    acc(ve) = make_const(t, 1);
    acc(ve) = acc(ve) * x;
  } else {
    Expr term = x;
    if (kind == kind::ReduceL1)
      term = Halide::select(x < make_zero(t), -x, x);
    else if (kind == kind::ReduceL2 || kind == kind::ReduceSumSquare)
      term = x * x;
    else if (kind == kind::ReduceLogSumExp)
      term = Halide::exp(x - mx(ve));
    acc(ve) = make_zero(t);
    acc(ve) += term;
  }
  Expr res = acc(ve);
  if (kind == kind::ReduceMean)
    res = t.is_float() ? res / Halide::cast(t, count) : res / Halide::cast(t, count);
  else if (kind == kind::ReduceL2)
    res = t.is_float() ? Halide::sqrt(res) : Halide::cast(t, Halide::sqrt(Halide::cast<double>(res)));
  else if (kind == kind::ReduceLogSum)
    res = Halide::log(res);
  else if (kind == kind::ReduceLogSumExp)
    res = Halide::log(res) + mx(ve);
  Func out("reduced");
  out(ve) = res;
  b.schedule = scheduleElementwise(b, out, v, o);
  scheduleAccumulator(b, acc, out, v, o);
  if (mx.defined()) scheduleAccumulator(b, mx, out, v, o);
  b.output(out);
  return b.finish();
}

// ArgMax / ArgMin along one axis: the first (or, select_last_index, the
// last) position of the extreme value.
std::optional<HalideKernel> argReduceKernel(Builder &b) {
  const Op &op = b.op;
  const TensorType &xt = b.inType(0), &o = b.outType();
  int64_t rank = static_cast<int64_t>(xt.rank());
  int64_t axis = op.getInt("axis", 0);
  if (axis < 0) axis += rank;
  bool keep = op.getInt("keepdims", 1) != 0, last = op.getInt("select_last_index", 0) != 0;
  bool isMax = op.kind == kind::ArgMax;
  std::vector<Var> v = Builder::vars(o.rank());
  std::vector<Expr> ve = Builder::exprs(v);
  RDom r(0, b.in(0).dim(hdim(rank, axis)).extent(), "r");
  std::vector<Expr> idx = reducedIndex(rank, {axis}, keep, v, {r.x});
  Expr x = b.in(0)(idx);
  Func acc("arg");
  acc(ve) = Halide::Tuple(Halide::cast<int64_t>(0), isMax ? lowest(x.type()) : highest(x.type()));
  Expr better = isMax ? (last ? x >= acc(ve)[1] : x > acc(ve)[1]) : (last ? x <= acc(ve)[1] : x < acc(ve)[1]);
  // The first element always counts (it may equal the initial extreme).
  better = better || r.x == 0;
  acc(ve) = Halide::Tuple(Halide::select(better, Halide::cast<int64_t>(r.x), acc(ve)[0]),
                          Halide::select(better, x, acc(ve)[1]));
  Func out("argreduce");
  out(ve) = acc(ve)[0];
  b.schedule = scheduleElementwise(b, out, v, o);
  if (b.manual() && o.rank() > 0) acc.compute_at(out, v[0]);
  b.output(out);
  return b.finish();
}

// CumSum along a constant axis: a scan in the reversed order when
// `reverse`, shifted by one when `exclusive`.
std::optional<HalideKernel> cumSumKernel(Builder &b) {
  const Op &op = b.op;
  const TensorType &xt = b.inType(0);
  int64_t rank = static_cast<int64_t>(xt.rank());
  const Tensor *c = constantOperand(op, 1);
  if (!c) throw KernelUnsupported("the axis is computed at run time");
  int64_t axis = c->toInts().at(0);
  if (axis < 0) axis += rank;
  bool exclusive = op.getInt("exclusive", 0) != 0, reverse = op.getInt("reverse", 0) != 0;
  int h = hdim(rank, axis);
  std::vector<Var> v = Builder::vars(rank);
  Expr n = b.in(0).dim(h).extent();
  // y: the input in scan order.
  auto at = [&](Expr i) {
    std::vector<Expr> idx = Builder::exprs(v);
    idx[h] = reverse ? n - 1 - i : i;
    return idx;
  };
  Func y("scan_in");
  y(Builder::exprs(v)) = b.in(0)(at(v[h]));
  Func s("scan");
  s(Builder::exprs(v)) = y(Builder::exprs(v));
  RDom r(1, Halide::max(n - 1, 0), "r");
  std::vector<Expr> cur = Builder::exprs(v), prev = Builder::exprs(v);
  cur[h] = r.x;
  prev[h] = r.x - 1;
  s(cur) = s(prev) + y(cur);
  Func out("cumsum");
  std::vector<Expr> src = at(v[h]);
  Expr value;
  if (exclusive) {
    std::vector<Expr> before = Builder::exprs(v);
    Expr i = reverse ? n - 1 - v[h] : Expr(v[h]);
    before[h] = Halide::max(i - 1, 0);
    value = Halide::select(i == 0, make_zero(halideType(xt.dtype)), s(before));
  } else {
    std::vector<Expr> in = Builder::exprs(v);
    in[h] = reverse ? n - 1 - v[h] : Expr(v[h]);
    value = s(in);
  }
  out(Builder::exprs(v)) = value;
  if (b.manual()) s.compute_root();
  b.schedule = b.manual() ? "scan computed at root" : "";
  b.output(out);
  return b.finish();
}

// Softmax / LogSoftmax / Hardmax along one axis (shifted by the maximum).
std::optional<HalideKernel> softmaxKernel(Builder &b) {
  const Op &op = b.op;
  const TensorType &xt = b.inType(0);
  int64_t rank = static_cast<int64_t>(xt.rank());
  int64_t axis = op.getInt("axis", -1);
  if (axis < 0) axis += rank;
  int h = hdim(rank, axis);
  std::vector<Var> v = Builder::vars(rank);
  std::vector<Expr> ve = Builder::exprs(v);
  // The row (all dims but the axis) as the vars of the statistics.
  std::vector<Var> rowVars;
  for (int d = 0; d < static_cast<int>(rank); ++d)
    if (d != h) rowVars.push_back(v[d]);
  std::vector<Expr> row = Builder::exprs(rowVars);
  RDom r(0, b.in(0).dim(h).extent(), "r");
  auto along = [&](Expr i) {
    std::vector<Expr> idx = ve;
    idx[h] = i;
    return idx;
  };
  Halide::Type t = halideType(xt.dtype);
  Func mx("row_max"), sum("row_sum"), out(op.kind == kind::Softmax ? "softmax" : "axiswise");
  if (op.kind == kind::Hardmax) {
    // The first position of the maximum.
    Func arg("row_arg");
    arg(row) = Halide::Tuple(0, lowest(t));
    Expr x = b.in(0)(along(r.x));
    Expr better = x > arg(row)[1] || r.x == 0;
    arg(row) =
        Halide::Tuple(Halide::select(better, r.x, arg(row)[0]), Halide::select(better, x, arg(row)[1]));
    out(ve) = Halide::select(v[h] == arg(row)[0], make_const(t, 1), make_zero(t));
    if (b.manual()) arg.compute_root();
    b.output(out);
    b.schedule = b.manual() ? "row statistics at root" : "";
    return b.finish();
  }
  mx(row) = lowest(t);
  mx(row) = Halide::max(mx(row), b.in(0)(along(r.x)));
  sum(row) = make_zero(t);
  sum(row) += Halide::exp(b.in(0)(along(r.x)) - mx(row));
  Expr x = b.in(0)(ve);
  if (op.kind == kind::Softmax)
    out(ve) = Halide::exp(x - mx(row)) / sum(row);
  else
    out(ve) = x - mx(row) - Halide::log(sum(row));
  if (b.manual()) {
    // The statistics of every row first (one pass each), then the output.
    mx.compute_root();
    sum.compute_root();
    b.schedule = scheduleElementwise(b, out, v, xt) + "; row statistics at root";
  }
  b.output(out);
  return b.finish();
}

// Inference-mode BatchNormalization: per channel (axis 1),
// (x - mean) / sqrt(var + epsilon) * scale + B (training mode: Moments.cpp).
std::optional<HalideKernel> batchNormKernel(Builder &b) {
  const Op &op = b.op;
  if (op.getInt("training_mode", 0) != 0) return batchNormTrainingKernel(b);  // Moments.cpp
  if (op.outputs.size() != 1) throw KernelUnsupported("running statistics are results only in training mode");
  const TensorType &xt = b.inType(0);
  size_t r = xt.rank();
  std::vector<Var> v = Builder::vars(r);
  Expr c = r >= 2 ? Expr(v[hdim(r, 1)]) : Expr(0);
  Halide::Type t = halideType(xt.dtype);
  Expr x = b.in(0)(Builder::exprs(v));
  Expr eps = make_const(t, op.getFloat("epsilon", 1e-5));
  Expr y = (x - b.in(3)(c)) / Halide::sqrt(b.in(4)(c) + eps) * b.in(1)(c) + b.in(2)(c);
  Func out("batch_norm");
  out(Builder::exprs(v)) = y;
  b.schedule = scheduleElementwise(b, out, v, xt);
  b.output(out);
  return b.finish();
}

// LayerNormalization over the dims from `axis` on, with the optional mean
// and inverse-std results (Norm.cpp has the fast kernel for the common
// case: the last axis, one result, f32).
std::optional<HalideKernel> layerNormAnyAxisKernel(Builder &b) {
  const Op &op = b.op;
  const TensorType &xt = b.inType(0);
  int64_t r = static_cast<int64_t>(xt.rank());
  int64_t axis = op.getInt("axis", -1);
  if (axis < 0) axis += r;
  int inner = static_cast<int>(r - axis);  // normalised halide dims 0..inner-1
  std::vector<Var> v = Builder::vars(r);
  std::vector<Expr> ve = Builder::exprs(v);
  std::vector<Expr> row(ve.begin() + inner, ve.end());
  Halide::Region ranges;
  Expr count = 1;
  for (int h = 0; h < inner; ++h) {
    ranges.emplace_back(0, b.in(0).dim(h).extent());
    count = count * b.in(0).dim(h).extent();
  }
  RDom rd(ranges, "r");
  std::vector<Expr> at;
  for (int h = 0; h < inner; ++h) at.push_back(rd[h]);
  at.insert(at.end(), row.begin(), row.end());
  Halide::Type t = halideType(xt.dtype);
  Expr n = Halide::cast(t, count);
  Func sum("ln_sum"), mean("ln_mean"), sq("ln_sq"), inv("ln_invstd");
  sum(row) = make_zero(t);
  sum(row) += b.in(0)(at);
  mean(row) = sum(row) / n;
  sq(row) = make_zero(t);
  Expr d = b.in(0)(at)-mean(row);
  sq(row) += d * d;
  inv(row) = make_const(t, 1) / Halide::sqrt(sq(row) / n + make_const(t, op.getFloat("epsilon", 1e-5)));
  auto bcast = [&](size_t i) {
    const TensorType &st = b.inType(i);
    std::vector<Expr> idx;
    for (size_t h = 0; h < st.rank(); ++h)
      idx.push_back(staticExtent(st, hdim(st.rank(), h)) == 1 && staticExtent(xt, hdim(r, h)) != 1
                        ? Expr(0)
                        : Expr(v[h]));
    return b.in(i)(idx);
  };
  Expr y = (b.in(0)(ve)-mean(row)) * inv(row) * bcast(1);
  if (b.has(2)) y = y + bcast(2);
  Func out("layer_norm");
  out(ve) = y;
  if (b.manual()) {
    mean.compute_root();
    inv.compute_root();
  }
  b.schedule = scheduleElementwise(b, out, v, xt) + "; row statistics at root";
  b.output(out);
  for (size_t k = 1; k < op.outputs.size(); ++k) {
    Func s(k == 1 ? "mean" : "invstd");
    s(ve) = k == 1 ? mean(row) : inv(row);
    b.output(s);
  }
  return b.finish();
}

}  // namespace

void addReduceKernels(KernelTable &t) {
  for (const char *k : {"ReduceSum", "ReduceMean", "ReduceMax", "ReduceMin", "ReduceProd", "ReduceL1",
                        "ReduceL2", "ReduceSumSquare", "ReduceLogSum", "ReduceLogSumExp"})
    t[k] = {reduceKernel};
  t["GlobalAveragePool"] = {reduceKernel};
  t["GlobalMaxPool"] = {reduceKernel};
  t["BatchNormalization"] = {batchNormKernel};
  t["LayerNormalization"] = {layerNormAnyAxisKernel};
  t["ArgMax"] = {argReduceKernel};
  t["ArgMin"] = {argReduceKernel};
  t["CumSum"] = {cumSumKernel};
  for (const char *k : {"Softmax", "LogSoftmax", "Hardmax"}) t[k] = {softmaxKernel};
}

}  // namespace etac::codegen::kernels
