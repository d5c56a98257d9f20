// Attention(q, k, v, mask?, positions?, inv_freq?) {heads, scale, causal,
// kv_heads, interleaved}: one fused kernel. Per batch, query tile of T rows
// and head: the scores of the tile against the keys (a strip of Lk x T, never
// the whole [B,H,Lq,Lk]), their softmax and the product with v, then the next
// tile.
//
// The strip is stored keys-major with the tile's queries as the vector lanes
// (s[j][u], query u of the tile): the score block broadcasts keys against a
// vector of queries, the softmax's max and sum are vector operations over
// keys (no horizontal reductions), and the PV block broadcasts the
// probabilities of one key, T consecutive floats, against vectors of v. Every
// stage is indexed by the tile t, so a causal op bounds each key loop by the
// tile's last query (t T + T - 1) and masks the keys past each query (p = 0);
// keys are rounded up to whole score blocks, the ones past Lk masked alike.
// RoPE is applied once to k (a rotated copy, rows of keys as in k) and to q
// once per head or per tile (transposed, queries innermost). k and v rows
// that fall into too few L1 sets are read from copies of one head. Where the
// heads are enough tasks, one parallel task per (batch, kv head) makes these
// copies in the L2 its tiles then read (head_tasks = 2); otherwise tasks are
// tiles, or (tile, head) pairs for long sequences of many heads, and each
// copy is a pass of its own.
//
// With --precision bf16 on a target with bf16 dot products (AVX512_BF16) the
// two products run as vdpbf16ps, 2-way dot products of bf16 pairs into f32:
// q (rotated, per tile) in pairs of features [d/2][T][2] against pairs of k
// broadcast from its rotated bf16 copy, rows [Lk][d]; the probabilities in
// pairs of keys [Lk/2][T][2] broadcast against v's bf16 copy in pairs of
// keys [Lk/2][dv][2]. RoPE, the scores, the softmax and its sum stay f32.
#include <limits>

#include "Kernels.h"
#include "etac/ir/PackedQkv.h"

namespace etac::codegen::kernels {

namespace {

// The tunable constants of the kernel, chosen by attentionTiles.
struct AttentionTiles {
  int queries = 8;    // T: the query tile, the vector lanes of the strip
  int keys = 8;       // keys per score block: accumulators T/vec x keys
  int pvQueries = 4;  // queries per PV block
  int pvVectors = 2;  // v vectors per key in the PV block (accumulators: pvQueries x pvVectors)
};

// AVX-512 has 32 vector registers: a 16-key score block (16 accumulators of
// 16 queries) and an 8 x 2 PV block (16 accumulators, each v vector read once
// for 8 queries; 16 x 2 would spill). AVX2 and NEON have 16 (NEON 32 of half
// the width): 8-query tiles, 8-key blocks and 4 x 2 PV blocks.
AttentionTiles attentionTiles(TargetFamily f) {
  AttentionTiles t;
  if (f == TargetFamily::X86Avx512) {
    t.queries = 16;
    t.keys = 16;
    t.pvQueries = 8;
  }
  return t;
}

// Rows read at or past `n` are clamped: tiles are rounded up, values past
// the end are computed and thrown away.
Expr clampRow(Expr i, Expr n) {
  return Halide::clamp(i, 0, n - 1);
}

// A dim's smallest value: a dynamic one with every symbol at 1 (unknown: 1).
int64_t minExtent(const Dim &d) {
  if (d.isConstant()) return d.value();
  if (d.isUnknown()) return 1;
  int64_t n = d.constantPart();
  for (const auto &[sym, coef] : d.terms()) n += coef;
  return std::max<int64_t>(n, 1);
}

}  // namespace

HalideKernel attentionKernel(Builder &b) {
  const Op &op = b.op;
  int heads = static_cast<int>(op.getInt("heads"));
  // Grouped-query attention: query head h reads k/v head h / group.
  int kvHeads = static_cast<int>(op.getInt("kv_heads", heads)), group = heads / kvHeads;
  bool causal = op.getInt("causal", 0) != 0, rope = b.has(4), interleaved = op.getInt("interleaved", 0) != 0;
  float scale = static_cast<float>(op.getFloat("scale", 1.0));
  // q, k, v: operands 0-2, or column blocks of operand 0 (pack-qkv), read
  // at column offsets qo, ko, vo of rows `rowFloats` apart.
  std::optional<PackedQkv> packed = packedQkv(op);
  const TensorType qt = packed ? qkvType(b.inType(0), *packed, 0) : b.inType(0),
                   kt = packed ? qkvType(b.inType(0), *packed, 1) : b.inType(1),
                   vt = packed ? qkvType(b.inType(0), *packed, 2) : b.inType(2);
  const int qo = packed ? int(packed->offset[0]) : 0, ko = packed ? int(packed->offset[1]) : 0,
            vo = packed ? int(packed->offset[2]) : 0;
  int64_t qd = staticExtent(qt, 2), vd = staticExtent(vt, 2);
  if (qd < 0 || vd < 0) throw Error(op.describe() + ": the feature sizes of q and v must be static");
  int dk = static_cast<int>(qd / heads), dv = static_cast<int>(vd / kvHeads), half = dk / 2;
  ImageParam q = b.in(0), k = b.in(qkvOperand(op, 1)), v = b.in(qkvOperand(op, 2));
  Expr lq = q.dim(1).extent(), lk = k.dim(1).extent();

  // Knobs: "tq" (queries per tile), "kb" (keys per score block), "pvq"
  // (queries per PV block) and "pv" (v vectors per key in it). None changes
  // the results: every sum runs over the keys in order, and the keys a tile
  // adds past a query (causal) or past Lk have p = 0. Short static sequences
  // (the temporal attention has 3 frames) get tiles and blocks no larger than
  // they are.
  int64_t slq = staticExtent(qt, 1), slk = staticExtent(kt, 1);
  AttentionTiles tiles = attentionTiles(b.family());
  auto fit = [](int64_t n, int def) { return n >= 1 && n < def ? static_cast<int>(n) : def; };
  int tq = fit(slq, tiles.queries);
  if (tq == tiles.queries) {
    std::vector<int> sizes;
    for (int c : {4, 8, 12, 16, 32})
      if (slq < 1 || c <= slq) sizes.push_back(c);
    tq = b.knob("tq", tiles.queries, sizes);
  }
  int kb = fit(slk, tiles.keys);
  if (kb == tiles.keys) {
    std::vector<int> sizes;
    for (int c : {4, 8, 12, 16})
      if (slk < 1 || c <= slk) sizes.push_back(c);
    kb = b.knob("kb", tiles.keys, sizes);
  }
  int pvq = std::min(tq, tiles.pvQueries);
  pvq = b.knob("pvq", pvq, dividing(tq, {1, 2, 4, 8, 12, 16}));
  tiles.pvVectors = b.knob("pv", tiles.pvVectors, {1, 2, 4});
  // bf16 products need pairs: an even head dim, and whole key pairs (a
  // short odd sequence's block takes one masked key more). Their query
  // lanes must be a whole vdpbf16ps (4, 8 or 16 lanes): Halide 14 computes
  // garbage for other widths (3 queries, the temporal attention, gave inf).
  const int vq = std::min(tq, b.vec());  // the query lanes
  const bool bf16 = b.opts.precision == Precision::BF16 && hasBf16DotProduct(b.opts.target) && dk % 2 == 0 &&
                    (vq == 4 || vq == 8 || vq == 16) && b.manual();
  if (bf16 && kb % 2) ++kb;
  // k and v are read in place, or from copies of one head (rows dk, dv
  // apart) made first. The score block broadcasts one element of each of
  // its kb keys, k rows a static stride apart (one base register), and the
  // PV block walks the keys' v rows. Rows 4 KiB apart (bench's LLM: 16 heads
  // of 64) put all of them into one set of the L1 (64-byte lines, 64 sets):
  // they evict each other, so there is a copy whatever the tasks (v:
  // etac_gemm_bench, 16 heads of 64, L = 448, one thread, alternating:
  // 123-125 -> 150-151 GFLOP/s). Rows in fewer sets than the block has keys
  // (bench's ViT: packed rows 3 KiB apart, 4 sets) are copied where the
  // copy is cheap, in per-head tasks (below): the bench model's ViT
  // attention, alternating profiled libraries, 18.5-18.8 -> 17.2-17.6 ms
  // per run. k is copied anyway for RoPE (rotated) and bf16. bf16 has its own
  // copy of v, in key pairs (vp).
  const int64_t rowFloats = packed ? staticExtent(b.inType(0), 2) : -1;  // packed: one row stride
  auto l1Sets = [&](int64_t floats) { return l1SetsOfRows((packed ? rowFloats : floats) * 4); };
  const int64_t kSets = l1Sets(int64_t(kvHeads) * dk), vSets = l1Sets(int64_t(kvHeads) * dv);
  // "head_tasks": how the parallel tasks split the work.
  //   0: one task per (batch, query tile), every head inside.
  //   1: one per (batch, query tile, head), heads outside the tiles. A tile
  //      reads the k and v of every key, so tasks of all heads stream all of
  //      them per tile; per head, consecutive tasks reuse one head's k and v
  //      from the L2. Default where one batch's k and v exceed half the
  //      assumed L2 (a dynamic length counted at its smallest, every symbol
  //      1): bench's LLM attention (448 keys, 16 heads of 64: 3.7 MB), not
  //      its ViT attention (256 keys, 4 heads: 512 KiB). With the v copy,
  //      alternating libraries of the bench model: 18.6-19.6 -> 16.2-16.6 ms
  //      per run in one sitting; etac_gemm_bench, 2 threads: +2-4 %.
  //   2: one per (batch, kv head), the tiles of its query heads inside, and
  //      the copies of k and v (and of q, rotated once, for RoPE) made in
  //      the task, into the L2 that its tiles then read. Modes 0 and 1 make
  //      each copy as a pass of its own over all heads before the tiles, a
  //      round trip of every k and v through memory, and rotate q per tile
  //      (four strided gathers per element). etac_gemm_bench, 2 threads,
  //      Zen 5, causal, 448 keys, 16 heads of 64: 204-208 -> 264-268
  //      GFLOP/s; the bench model's LLM attention 20.5 -> 15.2 ms per run.
  //      Default where there is a copy to make, one task's copies fit in
  //      half the assumed L2 and there are 2 tasks or more per thread (the
  //      heads' tasks are of equal work).
  const bool oneTile = slq >= 1 && slq <= tq;  // no tiles to order (the temporal attention)
  const int64_t minKeys = minExtent(kt.dims[1]), minQueries = minExtent(qt.dims[1]),
                minBatch = minExtent(qt.dims[0]);
  const int64_t kvBytes = minKeys * kvHeads * (dk + dv) * 4;
  const int64_t headBytes = (minKeys * (dk + dv) + (rope ? minQueries * dk * group : 0)) * 4;
  int tasksDefault = kvBytes > assumedL2Bytes(b.family()) / 2 ? 1 : 0;
  if ((rope || bf16 || kSets < kb || vSets < kb) && headBytes <= assumedL2Bytes(b.family()) / 2 &&
      minBatch * kvHeads >= 2 * machineThreads(b.opts))
    tasksDefault = 2;
  const int tasks = oneTile ? 0 : b.knob("head_tasks", tasksDefault, {0, 1, 2});
  const bool kCopy = rope || bf16 || kSets < (tasks == 2 ? kb : 2);
  const bool vCopy = !bf16 && vSets < (tasks == 2 ? kb : 2);
  auto f32 = [](Expr x) { return Halide::cast(Halide::Float(32), x); };
  auto toBf16 = [](Expr x) { return Halide::cast(Halide::BFloat(16), x); };

  Var e("e"), u("u"), t("t"), j("j"), h("h"), bb("b"), c("c"), l("l"), i("i");
  Expr query = t * tq + u;                           // query u of tile t
  Expr lastKey = Halide::min(lk, (t + 1) * tq) - 1;  // a tile's last key (causal)
  // RoPE tables over the d/2 angles: angle = float(pos) * inv_freq in f32, as
  // the reference computes it. Element e pairs with e +- d/2 (rotate-half,
  // angle e % (d/2)) or with e ^ 1 (interleaved, angle e / 2).
  Func cosT("rope_cos"), sinT("rope_sin");
  auto rotated = [&](const ImageParam &x, int col, Expr e, Expr row, Expr head, Expr batch) {
    Expr at = clampRow(row, x.dim(1).extent());
    Expr val = x(col + head * dk + e, at, batch);
    if (!rope) return val;
    if (interleaved) {
      Expr odd = e % 2 == 1;
      // Clamped so that bounds inference keeps the reads inside the head.
      Expr partner =
          x(col + head * dk + Halide::clamp(Halide::select(odd, e - 1, e + 1), 0, dk - 1), at, batch);
      Expr rot = Halide::select(odd, partner, -partner);
      return val * cosT(e / 2, at) + rot * sinT(e / 2, at);
    }
    Expr partner = x(col + head * dk + (e + half) % dk, at, batch);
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
  // q per tile, transposed (queries innermost); k as rows [Lk][d] per head,
  // the score block broadcasting one element of each of its keys (rows a
  // static stride apart: one base register): read in place, or a copy made
  // once (rotated for RoPE, bf16, or rows moved closer).
  // Per-head tasks rotate q once per head, rows as in q (q_rows), and the
  // tiles transpose from that copy.
  Func qr("q_rot"), kr("k_rows"), qrows("q_rows");
  const bool qCopy = rope && tasks == 2;
  // q carries the scale: the score strip is then the product itself, with
  // no multiply in the softmax's passes over it (exact for the 1/sqrt(d) of
  // a power-of-4 d; otherwise one rounding of q more).
  qrows(e, l, h, bb) = rotated(q, qo, e, l, h, bb) * scale;
  qr(u, e, t, h, bb) = qCopy ? qrows(e, clampRow(query, lq), h, bb) : rotated(q, qo, e, query, h, bb) * scale;
  Expr krow = rotated(k, ko, e, j, h, bb);  // h: the kv head
  kr(e, j, h, bb) = bf16 ? toBf16(krow) : krow;
  auto kAt = [&](Expr e, Expr j, Expr h) { return kCopy ? kr(e, j, h, bb) : k(ko + h * dk + e, j, bb); };
  Func vr("v_rows");
  vr(e, j, h, bb) = v(vo + h * dv + e, clampRow(j, lk), bb);  // h: the kv head
  auto vAt = [&](Expr e, Expr j, Expr h) { return vCopy ? vr(e, j, h, bb) : v(vo + h * dv + e, j, bb); };

  // Keys are iterated in whole score blocks: [0, lkr), lkr = Lk rounded up
  // to kb; a causal loop stops at the block that holds the tile's last key.
  Expr lkr = (lk + kb - 1) / kb * kb;
  auto keys = [&](const char *name) {
    RDom r(0, lkr, name);
    if (causal) r.where(r <= (lastKey / kb) * kb + (kb - 1));
    return r;
  };
  // Scores of the tile: dot(u, j) accumulated over the head dim (bf16: over
  // feature pairs, rp.x the pair, innermost, so that vectorised with the
  // queries it forms vdpbf16ps's 2-way dot products).
  RDom r(0, dk, "r"), rp(0, 2, 0, dk / 2, "rp");
  Func dot("dot"), qp("q_pairs");
  Var i2("i2"), r2("r2");
  dot(u, j, t, h, bb) = 0.f;
  if (bf16) {
    qp(i2, u, r2, t, h, bb) = toBf16(qr(u, 2 * r2 + i2, t, h, bb));
    dot(u, j, t, h, bb) +=
        f32(kAt(2 * rp.y + rp.x, clampRow(j, lk), h / group)) * f32(qp(rp.x, u, rp.y, t, h, bb));
  } else {
    dot(u, j, t, h, bb) += qr(u, r, t, h, bb) * kAt(r, clampRow(j, lk), h / group);
  }
  Expr score = dot(u, j, t, h, bb);
  // An additive mask is copied per tile and head into a strip shaped like
  // the scores (mask_tile), which the softmax reads. Read in place there (a
  // strided gather over the tile's query rows), Halide 14 gave NaN for every
  // query of the full tiles whenever a partial tile followed (a [1, 1, 21,
  // 21] mask; CodegenKernels.AttentionMasksWithAPartialTile).
  Func maskT("mask_tile");
  if (b.has(3)) {
    // The mask broadcasts to [B, H, Lq, Lk] from the right; unit dims read 0.
    const TensorType &mt = b.inType(3);
    std::vector<Expr> full = {clampRow(j, lk), clampRow(query, lq), h, bb}, idx;
    for (size_t d = 0; d < mt.rank(); ++d)
      idx.push_back(staticExtent(mt, hdim(mt.rank(), d)) == 1 ? Expr(0) : full[d]);
    maskT(u, j, t, h, bb) = b.in(3)(idx);
    score = score + maskT(u, j, t, h, bb);
  }
  Expr valid = j < lk;
  if (causal) valid = valid && j <= query;
  const Expr minusInf = Expr(-std::numeric_limits<float>::infinity());
  Func s("scores"), mx("row_max"), p("probs"), sum("row_sum"), o("pv");
  s(u, j, t, h, bb) = Halide::select(valid, score, minusInf);
  RDom rm = keys("rm"), rl = keys("rl"), ro = keys("ro");
  mx(u, t, h, bb) = minusInf;
  mx(u, t, h, bb) = Halide::max(mx(u, t, h, bb), s(u, rm, t, h, bb));
  // exp(-inf - max) is 0: the masked keys add nothing below.
  p(u, j, t, h, bb) = Halide::exp(s(u, j, t, h, bb) - mx(u, t, h, bb));
  sum(u, t, h, bb) = 0.f;
  sum(u, t, h, bb) += p(u, rl, t, h, bb);
  o(e, u, t, h, bb) = 0.f;
  Func pp("probs_pairs"), vp("v_pairs");
  RDom rq(0, 2, 0, lkr / 2, "rq");  // bf16: key pairs, rq.x the pair
  if (causal) rq.where(rq.y <= ((lastKey / kb) * kb + (kb - 1)) / 2);
  if (bf16) {
    pp(i2, u, r2, t, h, bb) = toBf16(p(u, 2 * r2 + i2, t, h, bb));
    vp(i2, e, r2, h, bb) = toBf16(v(vo + h * dv + e, clampRow(2 * r2 + i2, lk), bb));  // h: the kv head
    o(e, u, t, h, bb) += f32(pp(rq.x, u, rq.y, t, h, bb)) * f32(vp(rq.x, e, rq.y, h / group, bb));
  } else {
    o(e, u, t, h, bb) += p(u, ro, t, h, bb) * vAt(e, clampRow(ro, lk), h / group);
  }
  Func out("attention");
  out(c, i, bb) = o(c % dv, i % tq, i / tq, c / dv, bb) / sum(i % tq, i / tq, c / dv, bb);

  if (!b.manual()) {
    b.output(out);
    return b.finish();
  }
  // Schedule: out loops (b, query tile) fused and parallel, then head, then
  // the tile's rows and the head's features (vectorised).
  int ve = b.vec();
  while (ve > 1 && dv % ve) ve /= 2;
  Var hh("hh"), ev("ev"), io("io"), ii("ii"), tb("tb"), th("th");
  Var at = hh;  // where each (tile, head)'s strips are computed
  out.split(c, hh, ev, dv).split(i, io, ii, tq, Halide::TailStrategy::GuardWithIf);
  out.reorder(ev, ii, hh, io, bb);
  if (oneTile) {
    // One tile per batch (the temporal attention: 3 frames, 1536 batches):
    // tasks of 16 batches, not one parallel task per few hundred FLOPs.
    Var bo("bo"), bi("bi");
    out.split(bb, bo, bi, 16, Halide::TailStrategy::GuardWithIf).fuse(io, bi, tb).parallel(bo);
  } else if (tasks == 2) {
    // Query head hh = kv head hk * group + hg: a task per (batch, kv head).
    Var hk("hk"), hg("hg");
    out.split(hh, hk, hg, group).reorder(ev, ii, io, hg, hk, bb).fuse(hk, bb, tb).parallel(tb);
    at = io;
    if (qCopy) qrows.compute_at(out, hg).vectorize(e, std::min(b.vec(), dk));
  } else if (tasks == 1) {
    out.reorder(ev, ii, io, hh, bb).fuse(io, hh, th).fuse(th, bb, tb).parallel(tb);
    at = tb;
  } else {
    out.fuse(io, bb, tb).parallel(tb);
  }
  out.vectorize(ev, ve);
  // The tile's rotated queries, transposed (queries innermost).
  qr.compute_at(out, at).vectorize(u, vq);
  // The score block: kb keys x the tile's queries in registers, head dim
  // inside the key blocks.
  {
    Var jo("jo"), ji("ji");
    dot.compute_at(out, at).vectorize(u, vq);
    if (bf16) {
      qp.compute_at(out, at).reorder(i2, u, r2).vectorize(i2).vectorize(u, vq);
      dot.update()
          .split(j, jo, ji, kb)
          .reorder(rp.x, u, ji, rp.y, jo)
          .atomic(true)
          .vectorize(rp.x)
          .vectorize(u, vq)
          .unroll(ji);
    } else {
      dot.update().split(j, jo, ji, kb).reorder(u, ji, r, jo).vectorize(u, vq).unroll(ji);
    }
  }
  for (Func f : {mx, sum}) {
    f.compute_at(out, at).vectorize(u, vq);
    f.update().vectorize(u, vq);
  }
  p.compute_at(out, at).vectorize(u, vq);
  if (maskT.defined()) maskT.compute_at(out, at).vectorize(u, vq);
  // The PV block: per key pvVectors vectors of v times pvq queries
  // (accumulators in registers), keys inside, feature chunks and query
  // blocks outside.
  o.compute_at(out, at).vectorize(e, ve);
  {
    Var eo("eo"), ei("ei"), ev2("ev2"), evi("evi"), uo("uo"), ui("ui");
    int chunk = dv % (tiles.pvVectors * ve) == 0 ? tiles.pvVectors * ve : ve;
    Halide::Stage pv = o.update();
    pv.split(e, eo, ei, chunk).split(ei, ev2, evi, ve).split(u, uo, ui, pvq);
    if (bf16) {
      pp.compute_at(out, at).reorder(i2, u, r2).vectorize(i2).vectorize(u, vq);
      pv.reorder(rq.x, evi, ev2, ui, rq.y, uo, eo).atomic(true).vectorize(rq.x);
    } else {
      pv.reorder(evi, ev2, ui, ro, uo, eo);
    }
    pv.vectorize(evi).unroll(ev2).unroll(ui);
  }
  // One parallel loop over (head, batch): many small batches (the temporal
  // attention has 1536) must not each start a parallel loop of their own.
  Var hb("hb");
  int vk = b.vec();
  while (vk > 1 && dk % vk) vk /= 2;
  // Per-head tasks make the copies in the task; otherwise each is a pass
  // of its own, parallel over (head, batch).
  if (tasks == 2) {
    if (vCopy) vr.compute_at(out, tb).vectorize(e, ve);
    if (kCopy) kr.compute_at(out, tb).vectorize(e, vk);
    if (bf16) vp.compute_at(out, tb).reorder(i2, e, r2).vectorize(i2).vectorize(e, ve);
  } else {
    Var hb2("hb2");
    if (vCopy) vr.compute_root().reorder(e, j, h, bb).fuse(h, bb, hb).parallel(hb).vectorize(e, ve);
    if (kCopy) kr.compute_root().reorder(e, j, h, bb).fuse(h, bb, hb).parallel(hb).vectorize(e, vk);
    if (bf16)
      vp.compute_root()
          .reorder(i2, e, r2, h, bb)
          .fuse(h, bb, hb2)
          .parallel(hb2)
          .vectorize(i2)
          .vectorize(e, ve);
  }
  if (bf16) {
    b.bf16DotProducts = true;
    b.keyNote = "products:bf16";
  }
  if (rope) {
    cosT.compute_root();
    sinT.compute_root();
  }
  b.output(out);
  b.schedule =
      std::string("fused flash-style: parallel over (batch, ") +
      (tasks == 2 ? "kv head), its k and v copied in the task, per query head and " + std::to_string(tq) +
                        "-query tile"
       : tasks == 1 ? std::to_string(tq) + "-query tile, head), per task"
                    : std::to_string(tq) + "-query tile), per head") +
      " a keys-major score strip (queries as vector lanes, " + std::to_string(kb) +
      "-key register blocks), softmax over keys, PV blocks of " + std::to_string(pvq) + " queries x " +
      std::to_string(tiles.pvVectors) + " v vectors" + (vCopy ? " (v copied per head)" : "") +
      (bf16 ? ", both products bf16 pairs (vdpbf16ps)" : "") + (causal ? ", keys bounded by the tile" : "") +
      (qCopy  ? ", RoPE on q and k once per head"
       : rope ? ", RoPE on q per tile and on k once"
              : "");
  return b.finish();
}

}  // namespace etac::codegen::kernels
