// Normalisations by the moments of groups of elements over several axes:
// InstanceNormalization (per image and channel, over the spatial dims; then a
// per-channel scale and bias), training-mode BatchNormalization (per channel,
// over the batch and spatial dims; the running statistics updated by
// momentum) and MeanVarianceNormalization (over `axes`,
// by ONNX's definition (X - E[X]) / (sqrt(E[X^2] - E[X]^2) + 1e-9)). The
// statistics are Funcs over the kept dims, computed at root before the
// elementwise output.
#include <algorithm>

#include "Kernels.h"

namespace etac::codegen::kernels {

namespace {

using Halide::Internal::make_const;
using Halide::Internal::make_zero;

// The statistics of x (operand 0) over the Halide dims `reduced`: the kept
// vars, the element index of a group member (the RDom on the reduced dims,
// the kept vars elsewhere) and the group size.
struct Groups {
  std::vector<Var> kept;
  std::vector<Expr> member;
  Expr size;
  RDom r;
};

Groups groupsOf(Builder &b, const std::vector<Var> &v, const std::vector<int> &reduced) {
  Groups g;
  Halide::Region ranges;
  g.size = 1;
  for (int h : reduced) {
    Expr e = b.in(0).dim(h).extent();
    ranges.emplace_back(0, e);
    g.size = g.size * e;
  }
  g.r = RDom(ranges, "r");
  g.member.resize(v.size());
  int next = 0;
  for (size_t h = 0; h < v.size(); ++h) {
    if (std::find(reduced.begin(), reduced.end(), static_cast<int>(h)) != reduced.end()) {
      g.member[h] = g.r[next++];
    } else {
      g.member[h] = v[h];
      g.kept.push_back(v[h]);
    }
  }
  return g;
}

std::optional<HalideKernel> instanceNormKernel(Builder &b) {
  const TensorType &xt = b.inType(0);
  size_t r = xt.rank();
  if (r < 3) throw KernelUnsupported("expects X as [N, C, spatial...], got " + xt.str());
  std::vector<Var> v = Builder::vars(r);
  std::vector<Expr> ve = Builder::exprs(v);
  std::vector<int> spatial;
  for (size_t h = 0; h + 2 < r; ++h) spatial.push_back(static_cast<int>(h));
  Groups g = groupsOf(b, v, spatial);
  std::vector<Expr> kept = Builder::exprs(g.kept);
  Halide::Type t = halideType(xt.dtype);
  Expr n = Halide::cast(t, g.size), x = b.in(0)(g.member);
  // Two passes, as the evaluator: the mean, then the squared deviations.
  Func sum("in_sum"), mean("in_mean"), sq("in_sqdev"), inv("in_invstd");
  sum(kept) = make_zero(t);
  sum(kept) += x;
  mean(kept) = sum(kept) / n;
  sq(kept) = make_zero(t);
  sq(kept) += (x - mean(kept)) * (x - mean(kept));
  inv(kept) = make_const(t, 1) / Halide::sqrt(sq(kept) / n + make_const(t, b.op.getFloat("epsilon", 1e-5)));
  Expr c = v[r - 2];
  Func out("instance_norm");
  out(ve) = (b.in(0)(ve)-mean(kept)) * inv(kept) * b.in(1)(c) + b.in(2)(c);
  b.schedule = scheduleElementwise(b, out, v, xt);
  if (b.manual()) {
    mean.compute_root();
    inv.compute_root();
    b.schedule += "; statistics per (image, channel) at root";
  }
  b.output(out);
  return b.finish();
}

}  // namespace

std::optional<HalideKernel> batchNormTrainingKernel(Builder &b) {
  const Op &op = b.op;
  const TensorType &xt = b.inType(0);
  size_t r = xt.rank();
  if (r < 2) throw KernelUnsupported("expects X as [N, C, ...], got " + xt.str());
  std::vector<Var> v = Builder::vars(r);
  std::vector<Expr> ve = Builder::exprs(v);
  std::vector<int> reduced;
  for (size_t h = 0; h < r; ++h)
    if (h != r - 2) reduced.push_back(static_cast<int>(h));
  Groups g = groupsOf(b, v, reduced);
  std::vector<Expr> kept = Builder::exprs(g.kept);  // the channel
  Halide::Type t = halideType(xt.dtype);
  Expr n = Halide::cast(t, g.size), x = b.in(0)(g.member);
  // The batch's mean and (population) variance in two passes, as the evaluator.
  Func sum("bn_sum"), mean("bn_mean"), sq("bn_sqdev"), var("bn_var");
  sum(kept) = make_zero(t);
  sum(kept) += x;
  mean(kept) = sum(kept) / n;
  sq(kept) = make_zero(t);
  sq(kept) += (x - mean(kept)) * (x - mean(kept));
  var(kept) = sq(kept) / n;
  Expr c = v[r - 2];
  Expr eps = make_const(t, op.getFloat("epsilon", 1e-5));
  Func out("batch_norm_training");
  out(ve) = (b.in(0)(ve)-mean(c)) / Halide::sqrt(var(c) + eps) * b.in(1)(c) + b.in(2)(c);
  b.schedule = scheduleElementwise(b, out, v, xt);
  if (b.manual()) {
    mean.compute_root();
    var.compute_root();
    b.schedule += "; statistics per channel at root";
  }
  b.output(out);
  // running = input * momentum + batch * (1 - momentum), in the result's type.
  double momentum = op.getFloat("momentum", 0.9);
  for (size_t k = 1; k < op.outputs.size(); ++k) {
    Halide::Type rt = halideType(b.outType(k).dtype);
    Expr prev = Halide::cast(t, b.in(k == 1 ? 3 : 4)(v[0])), batch = k == 1 ? mean(v[0]) : var(v[0]);
    Func running(k == 1 ? "running_mean" : "running_var");
    running(v[0]) = Halide::cast(rt, prev * make_const(t, momentum) + batch * make_const(t, 1 - momentum));
    b.output(running);
  }
  return b.finish();
}

namespace {

std::optional<HalideKernel> meanVarianceNormKernel(Builder &b) {
  const TensorType &xt = b.inType(0);
  int64_t r = static_cast<int64_t>(xt.rank());
  std::vector<int> reduced;
  for (int64_t a : b.op.getInts("axes", {0, 2, 3})) {
    if (a < -r || a >= r)
      throw KernelUnsupported("axis " + std::to_string(a) + " is out of range for " + xt.str());
    int h = hdim(r, a < 0 ? a + r : a);
    if (std::find(reduced.begin(), reduced.end(), h) == reduced.end()) reduced.push_back(h);
  }
  std::sort(reduced.begin(), reduced.end());
  std::vector<Var> v = Builder::vars(r);
  std::vector<Expr> ve = Builder::exprs(v);
  Groups g = groupsOf(b, v, reduced);
  std::vector<Expr> kept = Builder::exprs(g.kept);
  Halide::Type t = halideType(xt.dtype);
  Expr n = Halide::cast(t, g.size), x = b.in(0)(g.member);
  Func sum("mvn_sum"), sumSq("mvn_sumsq"), mean("mvn_mean"), den("mvn_den");
  sum(kept) = make_zero(t);
  sum(kept) += x;
  sumSq(kept) = make_zero(t);
  sumSq(kept) += x * x;
  mean(kept) = sum(kept) / n;
  // E[X^2] - E[X]^2 may round below zero for a constant group: its standard
  // deviation is 0 there, not NaN.
  Expr var = Halide::max(sumSq(kept) / n - mean(kept) * mean(kept), make_zero(t));
  den(kept) = Halide::sqrt(var) + make_const(t, 1e-9);
  Func out("mvn");
  out(ve) = (b.in(0)(ve)-mean(kept)) / den(kept);
  b.schedule = scheduleElementwise(b, out, v, xt);
  if (b.manual()) {
    mean.compute_root();
    den.compute_root();
    b.schedule += "; statistics per group at root";
  }
  b.output(out);
  return b.finish();
}

}  // namespace

void addMomentKernels(KernelTable &t) {
  t["InstanceNormalization"] = {instanceNormKernel};
  t["MeanVarianceNormalization"] = {meanVarianceNormKernel};
}

}  // namespace etac::codegen::kernels
