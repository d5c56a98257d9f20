// RotaryEmbedding on its own (the RoPE that FuseAttention forms is usually
// absorbed into an Attention, whose kernel rotates q and k itself; this one is
// for a RoPE left outside any attention): x[..., L, d] at positions[L],
// x*cos + rot(x)*sin with the angle float(pos) * inv_freq[i] in f32 as the
// reference computes it; element e pairs with e +- d/2 (rotate-half, angle
// e % (d/2)) or with e ^ 1 (interleaved, angle e / 2).
#include "Kernels.h"

namespace etac::codegen::kernels {

namespace {

std::optional<HalideKernel> rotaryEmbeddingKernel(Builder &b) {
  const TensorType &xt = b.inType(0);
  size_t r = xt.rank();
  int64_t d = staticExtent(xt, r - 1);
  if (d < 2 || d % 2) throw KernelUnsupported("the rotated dim must be static and even, got " + xt.str());
  int half = static_cast<int>(d / 2), dd = static_cast<int>(d);
  bool interleaved = b.op.getInt("interleaved", 0) != 0;
  ImageParam x = b.in(0), pos = b.in(1), inv = b.in(2);
  Var i("i"), l("l");
  Func angle("rope_angle"), cosT("rope_cos"), sinT("rope_sin");
  angle(i, l) = Halide::cast<float>(pos(l)) * (b.inType(2).rank() == 2 ? inv(i, 0) : inv(i));
  cosT(i, l) = Halide::cos(angle(i, l));
  sinT(i, l) = Halide::sin(angle(i, l));
  std::vector<Var> v = Builder::vars(r);
  std::vector<Expr> ve = Builder::exprs(v), pe = ve;
  Expr e = v[0], row = v[1], rot, at;
  if (interleaved) {
    Expr odd = e % 2 == 1;
    pe[0] = Halide::clamp(Halide::select(odd, e - 1, e + 1), 0, dd - 1);  // clamped: reads stay in the row
    rot = Halide::select(odd, x(pe), -x(pe));
    at = e / 2;
  } else {
    pe[0] = Halide::clamp(Halide::select(e < half, e + half, e - half), 0, dd - 1);
    rot = Halide::select(e < half, -x(pe), x(pe));
    at = e % half;
  }
  Func out("rope");
  out(ve) = x(ve) * cosT(at, row) + rot * sinT(at, row);
  b.schedule = scheduleElementwise(b, out, v, xt);
  if (b.manual()) {
    cosT.compute_root();
    sinT.compute_root();
    b.schedule += "; cos/sin tables at root";
  }
  b.output(out);
  return b.finish();
}

}  // namespace

void addRopeKernels(KernelTable &t) {
  t["RotaryEmbedding"] = {rotaryEmbeddingKernel, true};
}

}  // namespace etac::codegen::kernels
