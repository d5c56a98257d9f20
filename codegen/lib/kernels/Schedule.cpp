// The common schedule of elementwise-shaped outputs; see Kernels.h.
#include "Kernels.h"

namespace etac::codegen::kernels {

std::string scheduleElementwise(Builder &b, Func out, const std::vector<Var> &v, const TensorType &t) {
  size_t r = t.rank();
  if (r == 0 || !b.manual()) return r == 0 ? "scalar" : "";
  int vec = b.vec();
  int64_t inner = staticExtent(t, r - 1);
  int vw = inner >= 0 && inner < vec ? static_cast<int>(std::max<int64_t>(inner, 1)) : vec;
  if (vw == vec) {
    // Wider vectors (several registers per op) where the row holds them.
    std::vector<int> widths;
    for (int w : {vec, 2 * vec, 4 * vec})
      if (inner < 0 || w <= inner) widths.push_back(w);
    if (widths.size() > 1) vw = b.knob("vec", vec, widths);
  }
  // A dynamic innermost dim may be shorter than a vector: guard the tail.
  out.vectorize(v[0], vw,
                inner >= vw ? Halide::TailStrategy::ShiftInwards : Halide::TailStrategy::GuardWithIf);
  std::string s = "vectorize " + std::to_string(vw);
  if (r == 1) return s;
  Var outer = v[1];
  for (size_t i = 2; i < r; ++i) {
    Var f("outer" + std::to_string(i));
    out.fuse(outer, v[i], f);
    outer = f;
  }
  // Chunks of about 16K elements per task by default.
  int64_t rowLen = inner > 0 ? inner : 128;
  int grain = b.knob("grain", 16384, {4096, 16384, 65536});
  int chunk = static_cast<int>(std::max<int64_t>(1, grain / rowLen));
  Var oo("oo"), oi("oi");
  out.split(outer, oo, oi, chunk, Halide::TailStrategy::GuardWithIf).parallel(oo);
  return s + ", outer dims fused, parallel chunks of " + std::to_string(chunk) + " rows";
}

void scheduleAccumulator(Builder &b, Func acc, Func out, const std::vector<Var> &v, const TensorType &o) {
  if (o.rank() == 0 || !b.manual()) return;
  int64_t inner = staticExtent(o, o.rank() - 1);
  int vw = inner >= 0 && inner < b.vec() ? static_cast<int>(std::max<int64_t>(inner, 1)) : b.vec();
  acc.compute_at(out, v[0]);
  acc.vectorize(v[0], vw, Halide::TailStrategy::GuardWithIf);
  for (int u = 0; u < acc.num_update_definitions(); ++u)
    acc.update(u).vectorize(v[0], vw, Halide::TailStrategy::GuardWithIf);
  b.schedule += "; reduction per output vector";
}

}  // namespace etac::codegen::kernels
