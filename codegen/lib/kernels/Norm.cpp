// RMSNorm and LayerNormalization over the last axis. Each row's sums are
// vector partial sums (rfactor over vector lanes) computed just before the
// row is written; rows go in parallel chunks.
#include "Kernels.h"

namespace etac::codegen::kernels {

namespace {

// sum_d g(d, rows...) over the last axis of D elements, as lane-wise partial
// sums combined at the end; computed per row of `out` at `at`. vec = 0:
// unscheduled (an autoscheduler schedules it; no rfactor).
Func rowSum(const std::string &name, const std::function<Expr(Expr, const std::vector<Expr> &)> &g,
            size_t rank, int d, int vec, const Halide::LoopLevel &at) {
  std::vector<Var> v = Builder::vars(rank);
  std::vector<Expr> rows(v.begin() + 1, v.end());
  RDom r(0, d, name + "_r");
  Func s(name);
  s(rows) = 0.f;
  s(rows) += g(r, rows);
  if (vec <= 0) return s;
  s.compute_at(at);
  if (d >= 2 * vec) {
    Halide::RVar ro("ro"), ri("ri");
    Var u("u");
    Func partial = s.update().split(r.x, ro, ri, vec).rfactor(ri, u);
    partial.compute_at(at).vectorize(u);
    partial.update().vectorize(u);
  }
  return s;
}

// Fuses the row vars of out (all but v[0]) and splits them into parallel
// chunks of about `grain` elements; returns the loop level of one row.
Halide::LoopLevel scheduleRows(Func out, const std::vector<Var> &v, int d, int vec, int grain) {
  out.vectorize(v[0], std::min(vec, d));
  if (v.size() < 2) return Halide::LoopLevel::root();
  Var row = v[1];
  for (size_t i = 2; i < v.size(); ++i) {
    Var f("rows" + std::to_string(i));
    out.fuse(row, v[i], f);
    row = f;
  }
  Var ro("ro"), ri("ri");
  out.split(row, ro, ri, std::max(1, grain / d), Halide::TailStrategy::GuardWithIf).parallel(ro);
  return Halide::LoopLevel(out, ri);
}

// The parallel grain knob: elements of the rows one task normalises.
int rowGrain(Builder &b) {
  return b.knob("grain", 8192, {2048, 8192, 32768});
}

int lastDim(const Builder &b) {
  int64_t d = staticExtent(b.inType(0), b.inType(0).rank() - 1);
  if (d < 1) throw Error(b.op.describe() + ": the normalised axis must be static");
  return static_cast<int>(d);
}

// Whether operand i is a constant of ones (fold-norm-scale leaves such a
// scale where it moved the scale into the next products' weights): the
// kernel then does not multiply by it. Noted in the key, so that a norm of
// the same types with a scale of its own gets its own kernel.
bool unitScale(Builder &b, size_t i) {
  const Tensor *t = constantOperand(b.op, i);
  if (!t || t->isPlaceholder() || !t->allEqual(1.0)) return false;
  b.keyNote = "unit_scale";
  return true;
}

std::vector<Expr> withFirst(Expr e, const std::vector<Expr> &rest) {
  std::vector<Expr> a = {e};
  a.insert(a.end(), rest.begin(), rest.end());
  return a;
}

}  // namespace

HalideKernel rmsNormKernel(Builder &b) {
  int d = lastDim(b), vec = b.manual() ? b.vec() : 0;
  size_t rank = b.inType(0).rank();
  float eps = static_cast<float>(b.op.getFloat("epsilon", 0.0));
  ImageParam x = b.in(0), w = b.in(1);
  std::vector<Var> v = Builder::vars(rank);
  std::vector<Expr> rows(v.begin() + 1, v.end());
  Func out("rmsnorm");
  Halide::LoopLevel at;  // bound below, once the row loop exists
  Func sq = rowSum(
      "sumsq",
      [&](Expr i, const std::vector<Expr> &r) {
        Expr e = x(withFirst(i, r));
        return e * e;
      },
      rank, d, vec, at);
  Expr inv = 1.f / Halide::sqrt(sq(rows) / static_cast<float>(d) + eps);
  bool unit = unitScale(b, 1);
  out(Builder::exprs(v)) = unit ? x(Builder::exprs(v)) * inv : x(Builder::exprs(v)) * inv * w(v[0]);
  if (b.manual()) at.set(scheduleRows(out, v, d, vec, rowGrain(b)));
  b.output(out);
  b.schedule = "per row: vector partial sums of x^2 (rfactor " + std::to_string(vec) + "), then the " +
               (unit ? "normalised" : "scaled") + " row vectorised" +
               (unit ? " (its scale of ones not multiplied by)" : "") + "; rows in parallel chunks";
  return b.finish();
}

HalideKernel layerNormKernel(Builder &b) {
  const TensorType &xt = b.inType(0);
  size_t rank = xt.rank();
  int64_t axis = b.op.getInt("axis", -1);
  if (axis != -1 && axis != static_cast<int64_t>(rank) - 1)
    throw Error(b.op.describe() + ": only the last axis is supported by the kernel");
  int d = lastDim(b), vec = b.manual() ? b.vec() : 0;
  float eps = static_cast<float>(b.op.getFloat("epsilon", 1e-5));
  ImageParam x = b.in(0);
  std::vector<Var> v = Builder::vars(rank);
  std::vector<Expr> rows(v.begin() + 1, v.end());
  // Scale and bias broadcast to [D] (shape [D] or [1]).
  auto lane = [&](size_t i, Expr at) {
    const TensorType &t = b.inType(i);
    std::vector<Expr> idx;
    for (size_t h = 0; h < t.rank(); ++h)
      idx.push_back(h == 0 && staticExtent(t, t.rank() - 1) != 1 ? at : Expr(0));
    return b.in(i)(idx);
  };
  Halide::LoopLevel at;  // bound below, once the row loop exists
  Func sum = rowSum(
      "sum", [&](Expr i, const std::vector<Expr> &r) { return x(withFirst(i, r)); }, rank, d, vec, at);
  Func mean("mean");
  mean(rows) = sum(rows) / static_cast<float>(d);
  // Two passes (mean, then squared deviations) as the reference does.
  Func sq = rowSum(
      "sqdev",
      [&](Expr i, const std::vector<Expr> &r) {
        Expr e = x(withFirst(i, r)) - mean(r);
        return e * e;
      },
      rank, d, vec, at);
  Expr inv = 1.f / Halide::sqrt(sq(rows) / static_cast<float>(d) + eps);
  bool unit = unitScale(b, 1);
  Expr y = (x(Builder::exprs(v)) - mean(rows)) * inv;
  if (!unit) y = y * lane(1, v[0]);
  if (b.has(2)) y = y + lane(2, v[0]);
  Func out("layernorm");
  out(Builder::exprs(v)) = y;
  if (b.manual()) {
    at.set(scheduleRows(out, v, d, vec, rowGrain(b)));
    mean.compute_at(at);
  }
  b.output(out);
  b.schedule = "per row: mean and squared deviations as vector partial sums (rfactor " + std::to_string(vec) +
               "), then the normalised row vectorised" +
               (unit ? " (its scale of ones not multiplied by)" : "") + "; rows in parallel chunks";
  return b.finish();
}

}  // namespace etac::codegen::kernels
