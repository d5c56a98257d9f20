// Attention(q, k, v, mask?, positions?, inv_freq?) {heads, scale, causal,
// kv_heads, interleaved}: one
// fused kernel. Per batch, query tile of T rows and head: the scores of the
// tile against the keys (a T x Lk strip, never the whole [B,H,Lq,Lk]), their
// softmax and the product with v, then the next tile. A causal op iterates
// keys j <= i only (the predicate bounds the key loops, and the score strip of
// a tile stops at its last query). RoPE is applied once to k (a transposed,
// rotated copy, keys innermost, so the score block reads keys as vectors) and
// per tile to q.
#include <limits>

#include "Kernels.h"

namespace etac::codegen::kernels {

namespace {

// The tunable constants of the kernel, chosen by attentionTiles.
struct AttentionTiles {
  int queries = 8;    // query tile: the score strip's rows, parallel with the batch
  int pvVectors = 2;  // v vectors per key in the PV block (accumulators: queries x pvVectors)
};

// On AVX-512 a 16-query tile reads each key vector for twice the queries
// (about 9 % faster on bench's LLM attention than 8, measured in CPU time;
// its 32 PV accumulators spill a little but still win); AVX2's 16 vector
// registers keep the 8-query tile.
AttentionTiles attentionTiles(TargetFamily f) {
  AttentionTiles t;
  if (f == TargetFamily::X86Avx512) t.queries = 16;
  return t;
}

// Rows read at or past `n` are clamped: tiles are rounded up, values past
// the end are computed and thrown away.
Expr clampRow(Expr i, Expr n) {
  return Halide::clamp(i, 0, n - 1);
}

}  // namespace

HalideKernel attentionKernel(Builder &b) {
  const Op &op = b.op;
  int heads = static_cast<int>(op.getInt("heads"));
  // Grouped-query attention: query head h reads k/v head h / group.
  int kvHeads = static_cast<int>(op.getInt("kv_heads", heads)), group = heads / kvHeads;
  bool causal = op.getInt("causal", 0) != 0, rope = b.has(4), interleaved = op.getInt("interleaved", 0) != 0;
  float scale = static_cast<float>(op.getFloat("scale", 1.0));
  int64_t qd = staticExtent(b.inType(0), 2), vd = staticExtent(b.inType(2), 2);
  if (qd < 0 || vd < 0) throw Error(op.describe() + ": the feature sizes of q and v must be static");
  int dk = static_cast<int>(qd / heads), dv = static_cast<int>(vd / kvHeads), half = dk / 2;
  ImageParam q = b.in(0), k = b.in(1), v = b.in(2);
  Expr lq = q.dim(1).extent(), lk = k.dim(1).extent();

  Var e("e"), i("i"), j("j"), h("h"), bb("b"), c("c"), l("l");
  // RoPE tables over the d/2 angles: angle = float(pos) * inv_freq in f32, as
  // the reference computes it. Element e pairs with e +- d/2 (rotate-half,
  // angle e % (d/2)) or with e ^ 1 (interleaved, angle e / 2).
  Func cosT("rope_cos"), sinT("rope_sin");
  auto rotated = [&](const ImageParam &x, Expr e, Expr row, Expr head, Expr batch) {
    Expr at = clampRow(row, x.dim(1).extent());
    Expr val = x(head * dk + e, at, batch);
    if (!rope) return val;
    if (interleaved) {
      Expr odd = e % 2 == 1;
      // Clamped so that bounds inference keeps the reads inside the head.
      Expr partner = x(head * dk + Halide::clamp(Halide::select(odd, e - 1, e + 1), 0, dk - 1), at, batch);
      Expr rot = Halide::select(odd, partner, -partner);
      return val * cosT(e / 2, at) + rot * sinT(e / 2, at);
    }
    Expr partner = x(head * dk + (e + half) % dk, at, batch);
    Expr rot = Halide::select(e < half, -partner, partner);
    return val * cosT(e % half, at) + rot * sinT(e % half, at);
  };
  if (rope) {
    const ImageParam &pos = b.in(4), &inv = b.in(5);
    Expr f = b.inType(5).rank() == 2 ? inv(e, 0) : inv(e);
    Func angle("rope_angle");
    angle(e, l) = Halide::cast<float>(pos(l)) * f;
    cosT(e, l) = Halide::cos(angle(e, l));
    sinT(e, l) = Halide::sin(angle(e, l));
  }
  Func qr("q_rot"), kt("k_rot_t");
  qr(e, i, h, bb) = rotated(q, e, i, h, bb);
  kt(j, e, h, bb) = rotated(k, e, j, h, bb);  // h: the kv head

  // Scores of the tile: dot(j, i) accumulated over the head dim.
  RDom r(0, dk, "r");
  Func dot("dot");
  dot(j, i, h, bb) = 0.f;
  dot(j, i, h, bb) += qr(r, i, h, bb) * kt(j, r, h / group, bb);
  Expr score = dot(j, i, h, bb) * scale;
  if (b.has(3)) {
    // The mask broadcasts to [B, H, Lq, Lk] from the right; unit dims read 0.
    const TensorType &mt = b.inType(3);
    std::vector<Expr> full = {clampRow(j, lk), clampRow(i, lq), h, bb}, idx;
    for (size_t d = 0; d < mt.rank(); ++d)
      idx.push_back(staticExtent(mt, hdim(mt.rank(), d)) == 1 ? Expr(0) : full[d]);
    score = score + b.in(3)(idx);
  }
  Func s("scores");
  s(j, i, h, bb) = score;
  auto keys = [&](const char *name) {
    RDom rj(0, lk, name);
    if (causal) rj.where(rj <= i);
    return rj;
  };
  RDom rm = keys("rm"), rl = keys("rl");
  // PV runs the keys outside a tile's queries (one v vector feeds all of
  // them), so a causal bound can only be the tile's last query; the keys
  // past each query have p = 0.
  // Short static sequences (the temporal attention has 3 frames) get tiles
  // and key vectors no larger than they are.
  int64_t slq = staticExtent(b.inType(0), 1), slk = staticExtent(b.inType(1), 1);
  // Knobs: "tq" (queries per tile; it bounds the causal PV loop, past each
  // query p = 0, so it never changes the result), "pv" (v vectors per key in
  // the PV block) and "kv" (keys per score-block vector) below. The softmax
  // sum's lane-wise partials keep the native width: their count sets the
  // summation order.
  AttentionTiles tiles = attentionTiles(b.family());
  int tq = slq >= 1 && slq < tiles.queries ? static_cast<int>(slq) : tiles.queries;
  if (tq == tiles.queries) {
    std::vector<int> sizes;
    for (int c : {4, 8, 12, 16})
      if (slq < 1 || c <= slq) sizes.push_back(c);
    tq = b.knob("tq", tiles.queries, sizes);
  }
  tiles.pvVectors = b.knob("pv", tiles.pvVectors, {1, 2, 4});
  RDom ro(0, lk, "ro");
  if (causal) ro.where(ro <= (i / tq) * tq + (tq - 1));
  // The lanes of the row max and row sum's partials (a vector of keys): the
  // native width, so that their count, which sets the summation order, does
  // not depend on a knob.
  const int lanes = slk >= 1 && slk < b.vec() ? static_cast<int>(slk) : b.vec();
  const Expr minusInf = Expr(-std::numeric_limits<float>::infinity());
  Func mx("row_max"), p("probs"), sum("row_sum"), o("pv");
  Func mxLanes("row_max_lanes"), sumLanes("row_sum_lanes");
  Var u("u");
  if (causal) {
    // Lane u of the partials reduces keys g*lanes + u over the key vectors g
    // that start at or before query i; keys past i are masked (-inf, p = 0).
    // The bound on g is a whole vector, so bounds inference keeps the score
    // strip at the tile's last query, and the lanes vectorise.
    RDom g(0, (lk + lanes - 1) / lanes, "g");
    g.where(g * lanes <= i);
    Expr key = g * lanes + u;
    mxLanes(u, i, h, bb) = minusInf;
    mxLanes(u, i, h, bb) =
        Halide::max(mxLanes(u, i, h, bb), Halide::select(key <= i, s(key, i, h, bb), minusInf));
    RDom ru(0, lanes, "ru");
    mx(i, h, bb) = minusInf;
    mx(i, h, bb) = Halide::max(mx(i, h, bb), mxLanes(ru, i, h, bb));
  } else {
    mx(i, h, bb) = minusInf;
    mx(i, h, bb) = Halide::max(mx(i, h, bb), s(rm, i, h, bb));
  }
  Expr prob = Halide::exp(s(j, i, h, bb) - mx(i, h, bb));
  p(j, i, h, bb) = causal ? Halide::select(j <= i, prob, 0.f) : prob;
  if (causal) {
    RDom g(0, (lk + lanes - 1) / lanes, "g");
    g.where(g * lanes <= i);
    sumLanes(u, i, h, bb) = 0.f;
    sumLanes(u, i, h, bb) += p(g * lanes + u, i, h, bb);
    RDom ru(0, lanes, "ru");
    sum(i, h, bb) = 0.f;
    sum(i, h, bb) += sumLanes(ru, i, h, bb);
  } else {
    sum(i, h, bb) = 0.f;
    sum(i, h, bb) += p(rl, i, h, bb);
  }
  o(e, i, h, bb) = 0.f;
  o(e, i, h, bb) += p(ro, i, h, bb) * v(h / group * dv + e, ro, bb);
  Func out("attention");
  out(c, i, bb) = o(c % dv, i, c / dv, bb) / sum(i, c / dv, bb);

  if (!b.manual()) {
    b.output(out);
    return b.finish();
  }
  // Schedule: out loops (b, query tile) fused and parallel, then head, then
  // the tile's rows and the head's features (vectorised).
  int vec = slk >= 1 && slk < b.vec() ? static_cast<int>(slk) : b.vec(), ve = b.vec();
  int kv = vec;
  if (kv == b.vec()) {
    std::vector<int> widths;
    for (int c : {b.vec() / 2, b.vec(), 2 * b.vec()})
      if (c >= 1 && (slk < 1 || c <= slk)) widths.push_back(c);
    kv = b.knob("kv", vec, widths);
  }
  while (ve > 1 && dv % ve) ve /= 2;
  Var hh("hh"), ev("ev"), io("io"), ii("ii"), t("t");
  out.split(c, hh, ev, dv).split(i, io, ii, tq, Halide::TailStrategy::GuardWithIf);
  out.reorder(ev, ii, hh, io, bb).fuse(io, bb, t).parallel(t).vectorize(ev, ve);
  qr.compute_at(out, hh);
  // Row max and row sum as lane-wise partials over vectors of keys. When
  // causal the algorithm has them already (mxLanes, sumLanes): rfactor of
  // split keys would hide the bound j <= i from bounds inference, and the
  // score strip would run over all keys instead of stopping at the tile's
  // last query (twice the work of the strip).
  for (auto [f, rk] : {std::pair{mx, rm}, std::pair{sum, rl}}) {
    f.compute_at(out, hh);
    if (causal) continue;
    Halide::RVar ko("ko"), ki("ki");
    Func partial = f.update().split(rk.x, ko, ki, lanes).rfactor(ki, u);
    partial.compute_at(out, hh).reorder_storage(u, i, h, bb).vectorize(u);
    partial.update().vectorize(u);
  }
  if (causal)
    for (Func f : {mxLanes, sumLanes}) {
      f.compute_at(out, hh).vectorize(u);
      f.update().vectorize(u);
    }
  p.compute_at(out, hh).vectorize(j, kv);
  o.compute_at(out, hh).vectorize(e, ve);
  // The PV block: per key one or two vectors of v times the tile's queries
  // (accumulators in registers), keys outside the queries, feature chunks
  // outermost.
  {
    Var eo("eo"), ei("ei"), ev2("ev2"), evi("evi"), ot("ot"), ou("ou");
    int chunk = dv % (tiles.pvVectors * ve) == 0 ? tiles.pvVectors * ve : ve;
    o.update()
        .split(e, eo, ei, chunk)
        .split(ei, ev2, evi, ve)
        .split(i, ot, ou, tq)
        .reorder(evi, ev2, ou, ro, ot, eo)
        .vectorize(evi)
        .unroll(ev2)
        .unroll(ou);
  }
  // The score block: vec keys x T queries in registers, head dim outermost.
  Var jo("jo"), ji("ji"), it("it"), iu("iu");
  dot.compute_at(out, hh).vectorize(j, kv);
  dot.update().split(j, jo, ji, kv).split(i, it, iu, tq).reorder(ji, iu, r, jo, it).vectorize(ji).unroll(iu);
  // One parallel loop over (head, batch): many small batches (the temporal
  // attention has 1536) must not each start a parallel loop of their own.
  Var hb("hb");
  kt.compute_root().reorder(j, e, h, bb).fuse(h, bb, hb).parallel(hb).vectorize(j, vec);
  if (rope) {
    cosT.compute_root();
    sinT.compute_root();
  }
  b.output(out);
  b.schedule = std::string("fused flash-style: parallel over (batch, ") + std::to_string(tq) +
               "-query tile), per head a " + std::to_string(kv) + "x" + std::to_string(tq) +
               " register-blocked score strip, softmax and PV in the tile" +
               (causal ? ", keys bounded by query" : "") +
               (rope ? ", RoPE on q per tile and on k once (transposed)" : "");
  return b.finish();
}

}  // namespace etac::codegen::kernels
