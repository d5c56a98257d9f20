// The register-blocked matrix product shared by Linear and SwiGLU; see MatMul.h.
#include "MatMul.h"

#include "etac/ir/OpKinds.h"

namespace etac::codegen::kernels {

int64_t staticRows(const TensorType &type) {
  int64_t rows = 1;
  for (size_t a = 0; a + 1 < type.rank(); ++a) {
    int64_t e = staticExtent(type, a);
    if (e < 0) return -1;
    rows *= e;
  }
  return rows;
}

Tiles matmulTiles(Builder &b, const std::string &prefix, int64_t n, int64_t rows, int64_t k, int64_t panelK) {
  Tiles t;
  t.scheduled = b.manual();
  int vec = b.vec();
  // Accumulators = (nr / v) * mr, leaving registers for the w vectors and the
  // broadcast a: 16 ymm on AVX2 (12 acc), 32 zmm on AVX-512 (24), 32 q on NEON (24).
  int nvec = 2, mr = 4;
  const int64_t l2 = assumedL2Bytes(b.family());
  switch (b.family()) {
    case TargetFamily::X86Avx2:
      nvec = 2, mr = 6;
      break;
    case TargetFamily::X86Avx512:
      nvec = 2, mr = 12;
      break;
    case TargetFamily::Arm64Neon:
      nvec = 4, mr = 6;
      break;
    case TargetFamily::Generic:
      nvec = 2, mr = 4;
      break;
  }
  // A block reads mr activation rows of K elements once per column block.
  // When 12 of them exceed two thirds of a 48 KiB L1 but 8 fit, 8 rows by
  // 3 vectors keep the 24 accumulators and the rows in L1 (bench's SwiGLU
  // gate/up product, K = 1024, as etac tune found), unless 3-vector
  // blocks leave a column tail of N/32 or more (a Linear of N = 1024).
  if (b.family() == TargetFamily::X86Avx512 && (rows < 0 || rows >= 8) && n >= 3 * vec) {
    int64_t eb = b.opts.precision == Precision::BF16 && b.isConstant(1) ? 2 : 4, l1 = 32 << 10;
    int64_t tail = (n + 3 * vec - 1) / (3 * vec) * (3 * vec) - n;
    if (12 * k * eb > l1 && 8 * k * eb <= l1 && tail * 32 < n) nvec = 3, mr = 8;
    // The block reads one line of each of its mr rows at a time. Rows a
    // multiple of 4 KiB apart (K = 1024 floats) all map to one set of a
    // 64-set L1, and 12 of them fill a 12-way set (Zen 5, Sapphire Rapids),
    // so the weight stream evicts a row line the next k needs. At most 8
    // rows per set leave ways for the weights: 4 vectors x 6 rows where
    // 4-vector blocks leave a small column tail, else 8 rows. Measured on
    // the Zen 5 host (etac_gemm_bench, 2 threads), 32x12 -> 64x6:
    // 18x256x1024x256 (bench's ViT MLP down) 346-365 -> 385-392 GFLOP/s,
    // 448x1024x1024 (its LLM o_proj) 366-369 -> 394-399; 32x8 measured the
    // same. In the bench model, alternating profiled libraries, within the
    // noise (those two products: 45-46 -> 45-45.5 ms per run). 6 rows, not 8, also keep a block whole over
    // images of 2 or 3 rows fused with the next dim (the TFM's [1536, 3, 1024]: 8-row blocks made its Linear
    // half as fast).
    const int64_t rowsFit = 8 * l1SetsOfRows(k * eb);
    if (mr > rowsFit) {
      int64_t tail4 = (n + 4 * vec - 1) / (4 * vec) * (4 * vec) - n;
      if (n >= 4 * vec && tail4 * 32 < n)
        nvec = 4, mr = 6;
      else
        mr = static_cast<int>(rowsFit);
    }
  }
  if (n < vec) {
    t.v = static_cast<int>(n);
    t.nr = static_cast<int>(n);
  } else {
    // Which knobs exist must not depend on another knob's value (a database
    // sets them all): nvec's candidates count native vectors, and a wider
    // vector (two registers per op, legal where N holds it) caps the count
    // at what N holds.
    t.v = n >= 2 * vec ? b.knob(prefix + "vec", vec, {vec, 2 * vec}) : vec;
    int most = static_cast<int>(std::min<int64_t>(4, n / vec));
    std::vector<int> counts;
    for (int c = 1; c <= most; ++c) counts.push_back(c);
    int def = std::max(1, std::min(nvec, most));
    int count = counts.size() > 1 ? b.knob(prefix + "nvec", def, counts) : def;
    t.nr = t.v * static_cast<int>(std::max<int64_t>(1, std::min<int64_t>(count, n / t.v)));
  }
  {
    int def = rows >= 0 ? static_cast<int>(std::max<int64_t>(1, std::min<int64_t>(mr, rows))) : mr;
    std::vector<int> sizes;
    for (int c : {1, 2, 4, 6, 8, 12, 16})
      if (rows < 0 || c <= rows) sizes.push_back(c);
    t.mr = sizes.size() > 1 ? b.knob(prefix + "mr", def, sizes) : def;
  }
  std::vector<int> unrolls = dividing(k, {1, 2, 4, 8});
  int ku = k % 4 == 0 ? 4 : 1;
  t.ku = unrolls.size() > 1 ? b.knob(prefix + "ku", ku, unrolls) : ku;
  // Panels: the largest number of blocks dividing the block count whose
  // weights fit the budget (default half the L2; the other half: the row
  // tiles' operands and outputs passing through).
  int64_t blocks = (n + t.nr - 1) / t.nr;
  int budgetKib = static_cast<int>(l2 / 2 / 1024);
  // Panels are used by packed Linear weights and by SwiGLU's products.
  bool panelled = b.isConstant(1) || b.op.kind == kind::SwiGLU;
  if (panelled) budgetKib = b.knob(prefix + "panel_kib", budgetKib, {0, 256, 512, 1024, 2048, 4096});
  if (budgetKib == 0) {
    t.panel = 0;
  } else {
    int64_t fit = std::max<int64_t>(1, int64_t(budgetKib) * 1024 / (panelK * t.nr * 4));
    t.panel = 1;
    for (int64_t d = 1; d <= blocks; ++d)
      if (blocks % d == 0 && d <= fit) t.panel = static_cast<int>(d);
    if (t.panel == blocks) t.panel = 0;  // everything fits: no panel loop
  }
  if (rows != 1) {  // one row: no row tiles to claim
    int64_t cols = (t.panel ? t.panel : blocks) * t.nr, panels = t.panel ? blocks / t.panel : 1;
    int64_t tiles = rows >= 0 ? (rows + t.mr - 1) / t.mr : 8;
    // Panel tasks by default where every thread gets at least 4 panels (8 on
    // 2 threads). Measured on the Zen 5 host (etac_gemm_bench --cold, 2
    // threads): SwiGLU 122x1024x2816 345 -> 366-377 GFLOP/s, 448x1024x2816
    // 395 -> 415-420, 122x1024x3072 352 -> 367-375, 448x1024x3072 within
    // the noise (393-414 -> 404-406).
    if (panelled)
      t.panelTasks =
          b.knob(prefix + "panel_tasks", t.panel && panels >= 4 * machineThreads(b.opts) ? 1 : 0, {0, 1}) &&
          t.panel;
    double flops = 2.0 * (t.panelTasks ? tiles : 1) * t.mr * double(cols) * double(panelK);
    int64_t tasks = t.panelTasks ? panels : tiles * panels;
    int group = 1;
    while (group < 8 && flops * group < 4e6 && tasks / (2 * group) >= 32) group *= 2;
    t.group = b.knob(prefix + "group", group, {1, 2, 4, 8});
  }
  return t;
}

void useBf16(Builder &b, Tiles &t, int64_t k) {
  t.bf16 = t.packed && b.opts.precision == Precision::BF16;
  t.pairs = t.bf16 && hasBf16DotProduct(b.opts.target) && k % 2 == 0;
}

ImageParam packedPanels(Builder &b, size_t i, const Tiles &t) {
  const TensorType &wt = b.inType(i);
  int64_t k = staticExtent(wt, 0), n = staticExtent(wt, 1);
  return packedPanels(b, i, t, k, n, "", [n](int64_t r, int64_t c) { return r * n + c; });
}

ImageParam packedPanels(Builder &b, size_t i, const Tiles &t, int64_t k, int64_t n, const std::string &view,
                        std::function<int64_t(int64_t, int64_t)> at) {
  int nr = t.nr;
  int64_t panels = (n + nr - 1) / nr;
  bool bf16 = t.bf16, pairs = t.pairs;
  ImageParam p(bf16 ? Halide::BFloat(16) : Halide::Float(32), pairs ? 4 : 3, "in" + std::to_string(i));
  int d = 0;
  if (pairs) p.dim(d++).set_bounds(0, 2).set_stride(1);
  p.dim(d++).set_bounds(0, nr).set_stride(pairs ? 2 : 1);
  p.dim(d++).set_bounds(0, static_cast<int>(pairs ? k / 2 : k)).set_stride(pairs ? 2 * nr : nr);
  p.dim(d++).set_bounds(0, static_cast<int>(panels)).set_stride(static_cast<int>(k * nr));
  b.params.at(i) = p;
  PackedOperand pk;
  pk.operand = i;
  pk.shape = pairs ? std::vector<int64_t>{panels, k / 2, nr, 2} : std::vector<int64_t>{panels, k, nr};
  pk.layout = view + (pairs ? "pairs" : "panels") + std::to_string(nr) + (bf16 ? "_bf16" : "");
  pk.dtype = bf16 ? DType::BF16 : DType::F32;
  // Element (column c, row r) goes where the kernel reads it; the same
  // offset in both layouts up to the pair interleave, zero past column N.
  pk.pack = [k, n, nr, panels, bf16, pairs, at](const Tensor &w) {
    Tensor out(bf16 ? DType::BF16 : DType::F32,
               pairs ? std::vector<int64_t>{panels, k / 2, nr, 2} : std::vector<int64_t>{panels, k, nr});
    const float *src = static_cast<const float *>(w.raw());
    for (int64_t q = 0; q < panels; ++q)
      for (int64_t r = 0; r < k; ++r)
        for (int64_t j = 0; j < nr; ++j) {
          int64_t c = q * nr + j;
          float v = c < n ? src[at(r, c)] : 0.f;
          int64_t to = pairs ? ((q * (k / 2) + r / 2) * nr + j) * 2 + r % 2 : (q * k + r) * nr + j;
          if (bf16)
            out.data<uint16_t>()[to] = floatToBf16(v);
          else
            out.data<float>()[to] = v;
        }
    return out;
  };
  b.packed.push_back(pk);
  if (pairs) b.bf16DotProducts = true;
  return p;
}

Func bf16Rows(const Func &a, const std::string &name) {
  Var k("k"), m("m");
  Func f(name);
  f(k, m) = Halide::cast(Halide::BFloat(16), a(k, m));
  return f;
}

ActivationRows activationRows(Builder &b, const std::string &prefix, const Func &a, int64_t k,
                              int elemBytes) {
  constexpr int64_t kLine = 64;
  ActivationRows r;
  r.rows = a;
  r.k = k;
  if (!b.knob(prefix + "pad_a", 0, {0, 1})) return r;
  Var kk("k"), m("m");
  r.copy = Func(a.name() + "_padded");
  // Columns past K are never read by the blocks; they only widen the rows.
  r.copy(kk, m) = a(Halide::min(kk, static_cast<int>(k) - 1), m);
  r.pad = static_cast<int>(kLine / elemBytes);
  r.rows = r.copy;
  return r;
}

void ActivationRows::schedule(const Halide::LoopLevel &task, int v) const {
  if (!copy.defined()) return;
  Func f = copy;  // a handle: scheduling changes the Func itself
  Var kk = f.args()[0];
  f.compute_at(task).bound(kk, 0, static_cast<int>(k) + pad).vectorize(kk, v);
}

namespace {

using Halide::Internal::Cast;
using Halide::Internal::Shuffle;

struct HoistBf16Widening : Halide::Internal::IRMutator {
  using IRMutator::visit;
  // broadcast(f32(x_bf16), n) -> f32(broadcast(x_bf16, n))
  Expr visit(const Shuffle *s) override {
    if (s->is_broadcast() && s->vectors.size() == 1)
      if (const Cast *c = s->vectors[0].as<Cast>())
        if (c->type.is_float() && c->value.type().is_bfloat())
          return Cast::make(s->type, Shuffle::make_broadcast(mutate(c->value), s->broadcast_factor()));
    return IRMutator::visit(s);
  }
};

}  // namespace

Halide::Internal::IRMutator *makeBf16BroadcastPass() {
  return new HoistBf16Widening;
}

Func panelView(const ImageParam &w, int64_t n, int nr, const std::string &name) {
  Var j("j"), kk("k"), q("p");
  Func f(name);
  f(j, kk, q) = w(Halide::min(q * nr + j, static_cast<int>(n) - 1), kk);
  return f;
}

Func packedBlock(const std::string &name, const Func &a, const Func &wp, int k, const Func &bias,
                 const Tiles &t, const Halide::LoopLevel &at) {
  Var j("j"), q("p"), m("m"), jo("jo"), ji("ji"), mo("mo"), mi("mi");
  auto f32 = [](Expr e) { return Halide::cast(Halide::Float(32), e); };
  // pairs: r.x the pair (k = 2*r.y + r.x), innermost, so that vectorised
  // with the columns it forms the 2-way dot products of vdpbf16ps.
  RDom r = t.pairs ? RDom(0, 2, 0, k / 2, name + "_k") : RDom(0, k, name + "_k");
  Func acc(name);
  acc(j, q, m) = bias.defined() ? bias(q * t.nr + j) : Expr(0.f);
  if (t.pairs)
    acc(j, q, m) += f32(a(2 * r.y + r.x, m)) * f32(wp(r.x, j, r.y, q));
  else
    acc(j, q, m) += f32(a(r, m)) * f32(wp(j, r, q));
  if (!t.scheduled) return acc;
  // k outermost inside the block, the mr x nr accumulators unrolled into
  // registers: per k, nr/v vector loads of the panel and mr broadcasts.
  acc.compute_at(at)
      .split(m, mo, mi, t.mr)
      .split(j, jo, ji, t.v)
      .reorder(ji, jo, mi, q, mo)
      .vectorize(ji)
      .unroll(jo)
      .unroll(mi);
  Halide::Stage u = acc.update();
  u.split(m, mo, mi, t.mr).split(j, jo, ji, t.v);
  Halide::RVar kr = t.pairs ? r.y : r.x;
  int steps = t.pairs ? k / 2 : k;
  std::vector<Halide::VarOrRVar> order;
  if (t.pairs) order.push_back(r.x);
  for (Halide::VarOrRVar x : {ji, jo, mi}) order.push_back(x);
  if (t.ku > 1 && steps % t.ku == 0) {
    Halide::RVar ko("ko"), ki("ki");
    u.split(kr, ko, ki, t.ku);
    for (Halide::VarOrRVar x : {Halide::VarOrRVar(ki), Halide::VarOrRVar(ko)}) order.push_back(x);
    for (Halide::VarOrRVar x : {q, mo}) order.push_back(x);
    u.reorder(order).unroll(ki);
  } else {
    for (Halide::VarOrRVar x : {Halide::VarOrRVar(kr), Halide::VarOrRVar(q), Halide::VarOrRVar(mo)})
      order.push_back(x);
    u.reorder(order);
  }
  if (t.pairs) u.atomic(true).vectorize(r.x);
  u.vectorize(ji).unroll(jo).unroll(mi);
  return acc;
}

Func registerBlock(const std::string &name, const Func &a, const Func &w, int k, const Func &bias,
                   const Tiles &t, const Halide::LoopLevel &at) {
  Var n("n"), m("m"), no("no"), ni("ni"), mo("mo"), mi("mi");
  RDom r(0, k, name + "_k");
  Func acc(name);
  acc(n, m) = bias.defined() ? bias(n) : Expr(0.f);
  acc(n, m) += a(r, m) * w(n, r);
  if (!t.scheduled) return acc;
  acc.compute_at(at)
      .split(m, mo, mi, t.mr)
      .split(n, no, ni, t.v)
      .reorder(ni, no, mi, mo)
      .vectorize(ni)
      .unroll(no)
      .unroll(mi);
  Halide::Stage u = acc.update();
  u.split(m, mo, mi, t.mr).split(n, no, ni, t.v);
  if (t.ku > 1 && k % t.ku == 0) {
    Halide::RVar ko("ko"), ki("ki");
    u.split(r.x, ko, ki, t.ku).reorder(ni, no, mi, ki, ko, mo).unroll(ki);
  } else {
    u.reorder(ni, no, mi, r.x, mo);
  }
  u.vectorize(ni).unroll(no).unroll(mi);
  return acc;
}

namespace {

// Halide dims 1.. of `type` that are not statically one, innermost first.
std::vector<int> rowDims(const TensorType &type) {
  std::vector<int> dims;
  for (size_t h = 1; h < type.rank(); ++h)
    if (staticExtent(type, hdim(type.rank(), h)) != 1) dims.push_back(static_cast<int>(h));
  return dims;
}

Expr extentOf(const ImageParam &x, const TensorType &type, int h) {
  int64_t e = staticExtent(type, hdim(type.rank(), h));
  return e >= 0 ? Expr(static_cast<int>(e)) : x.dim(h).extent();
}

}  // namespace

Func clampedRows(const ImageParam &x, const TensorType &type, const std::string &name, const Expr &exact) {
  Var k("k"), m("m");
  std::vector<int> dims = rowDims(type);
  Expr rows = 1;
  for (int h : dims) rows = rows * extentOf(x, type, h);
  Expr row = Halide::min(m, rows - 1);
  // Inside the specialisation on `exact` the simplifier knows it true, and
  // the rows are read unclamped.
  if (exact.defined()) row = Halide::select(exact, m, row);
  std::vector<Expr> idx(type.rank(), Expr(0));
  idx[0] = k;
  for (size_t i = 0; i < dims.size(); ++i) {
    Expr e = extentOf(x, type, dims[i]);
    idx[dims[i]] = i + 1 == dims.size() ? row : row % e;
    row = row / e;
  }
  Func f(name);
  f(k, m) = x(idx);
  return f;
}

Expr flatRow(const std::vector<Var> &v, const ImageParam &x, const TensorType &type) {
  std::vector<int> dims = rowDims(type);
  Expr row = 0;
  for (size_t i = dims.size(); i-- > 0;) row = row * extentOf(x, type, dims[i]) + v[dims[i]];
  return row;
}

Var parallelTasks(Halide::Stage s, const Var &tasks, int group) {
  if (group <= 1) {
    s.parallel(tasks);
    return tasks;
  }
  Var claim(tasks.name() + "_claim"), task(tasks.name() + "_task");
  // Guarded: the task count need not be a multiple of the group.
  s.split(tasks, claim, task, group, Halide::TailStrategy::GuardWithIf).parallel(claim);
  return task;
}

std::string claimText(int group) {
  return group > 1 ? ", " + std::to_string(group) + " tasks per claim" : "";
}

std::string parallelText(const Tiles &t) {
  return std::string(t.panelTasks ? "panels parallel (all row tiles of a panel in one task)"
                                  : "row tiles parallel") +
         claimText(t.group);
}

namespace {

// The row var scheduleRowsOut tiles: the row dims that are not statically
// one, innermost first, fused outward only while they are shorter than a
// tile: the block then indexes its rows as i + E*j without a modulo hiding
// them (fusing a dim of E >= mr rows would make each tile's block span E
// rows).
struct TiledRows {
  std::vector<int> dims;  // rowDims(type)
  size_t fused = 0;       // dims[0, fused) form the tiled var
  int64_t extent = 1;     // its static extent (-1: dynamic)
  Expr rows = 1;          // its extent
};

TiledRows tiledRows(const TensorType &type, const ImageParam &x, int mr) {
  TiledRows r;
  r.dims = rowDims(type);
  if (r.dims.empty()) return r;
  r.fused = 1;
  r.extent = staticExtent(type, hdim(type.rank(), r.dims[0]));
  r.rows = extentOf(x, type, r.dims[0]);
  while (r.fused < r.dims.size() && r.extent >= 0 && r.extent < mr) {
    int64_t e = staticExtent(type, hdim(type.rank(), r.dims[r.fused]));
    r.extent = e < 0 ? -1 : r.extent * e;
    r.rows = r.rows * extentOf(x, type, r.dims[r.fused]);
    ++r.fused;
  }
  return r;
}

}  // namespace

Expr wholeBlocks(const TensorType &type, const ImageParam &x, int mr) {
  TiledRows r = tiledRows(type, x, mr);
  return !r.dims.empty() && (r.extent < 0 || r.extent < mr) ? r.rows >= mr : Expr();
}

RowLoops scheduleRowsOut(Func out, const std::vector<Var> &v, const TensorType &type, const Tiles &t,
                         const ImageParam &x) {
  TiledRows r = tiledRows(type, x, t.mr);
  const std::vector<int> &dims = r.dims;
  const size_t fused = r.fused;
  Var no("no"), ni("ni"), mo("mo"), mi("mi");
  Var m = dims.empty() ? Var("m1") : v[dims[0]];
  for (size_t i = 1; i < fused; ++i) {
    Var f("rows" + std::to_string(i));
    out.fuse(m, v[dims[i]], f);
    m = f;
  }
  bool hasRows = !dims.empty();
  // Row tiles shifted inwards keep every block exactly nr x mr, so the
  // accumulators have constant indices and live in registers. That needs at
  // least mr rows: static shapes have them (mr is capped by the row count,
  // and a short fused dim is fused further), dynamic ones get that schedule
  // specialised and a guarded one for shorter inputs.
  // Panels (packed weights): blocks must start at multiples of nr to read
  // one panel each, so a column tail is guarded rather than shifted.
  int64_t n = staticExtent(type, type.rank() - 1);
  Var pn("pn"), nIn("n_in");
  bool panels = t.packed && t.panel > 0;
  auto colTail = n % t.nr == 0 ? Halide::TailStrategy::ShiftInwards : Halide::TailStrategy::GuardWithIf;
  Halide::LoopLevel task = Halide::LoopLevel::root();
  auto tile = [&](Halide::Stage s, Halide::TailStrategy rowTail) {
    if (panels)
      s.split(v[0], pn, nIn, t.panel * t.nr, colTail).split(nIn, no, ni, t.nr, colTail);
    else
      s.split(v[0], no, ni, t.nr, t.packed ? colTail : Halide::TailStrategy::ShiftInwards);
    if (hasRows) {
      s.split(m, mo, mi, t.mr, rowTail);
      // Row tiles and the remaining (outer) row dims: one parallel loop.
      Var tiles = mo;
      for (size_t i = fused; i < dims.size(); ++i) {
        Var f("tiles" + std::to_string(i));
        s.fuse(tiles, v[dims[i]], f);
        tiles = f;
      }
      if (panels && t.panelTasks) {
        // Panels parallel, each worker sweeping all row tiles of its panel.
        s.reorder(ni, mi, no, tiles, pn);
        parallelTasks(s, pn, t.group);
        task = Halide::LoopLevel(out, tiles);
      } else {
        if (panels) {
          // (panel, row tile) as one parallel loop, panels outer: the workers
          // take neighbouring tasks, so they share a panel at a time, and many
          // cores have (row tiles x panels) tasks to balance, not row tiles only.
          Var tp("tiles_panels");
          s.reorder(ni, mi, no, tiles, pn).fuse(tiles, pn, tp);
          tiles = tp;
        } else {
          s.reorder(ni, mi, no, tiles);
        }
        task = Halide::LoopLevel(out, parallelTasks(s, tiles, t.group));
      }
    } else if (panels) {
      s.reorder(ni, no, pn);
    }
    s.vectorize(ni, t.v);
  };
  Expr whole = wholeBlocks(type, x, t.mr);
  if (whole.defined()) {
    tile(out.specialize(whole), Halide::TailStrategy::ShiftInwards);
    tile(out, Halide::TailStrategy::GuardWithIf);
  } else {
    tile(out, Halide::TailStrategy::ShiftInwards);
  }
  RowLoops loops;
  loops.block = Halide::LoopLevel(out, no);
  loops.tile = task;
  // Where the tiled row var is one dim, a block is at most mr flat rows (mr
  // of them, or fewer in a guarded tail). A fused var's block is the box of
  // the dims' ranges, which can be larger (2 images of 5 rows in 6-row
  // blocks: one block spans 10).
  loops.mrRows = hasRows && fused == 1;
  return loops;
}

void boundBlockRows(Func acc, const RowLoops &loops, const Tiles &t) {
  if (loops.mrRows && t.scheduled) acc.bound_extent(acc.args().back(), t.mr);
}

}  // namespace etac::codegen::kernels
