// The register-blocked matrix product shared by Linear and SwiGLU: the
// operand rows are flattened (all axes but the last form one row index), and
// an accumulator tile of nr columns x mr rows stays in registers while the
// contraction runs over K. Constant weights are packed at compile time into
// column panels [N/nr][K][nr] (PackedOperand), so a register block streams
// its K x nr weights contiguously, and the columns are swept in L2-sized
// panels, each reused by every row tile before the next one is read.
#pragma once

#include <functional>

#include "KernelUtil.h"

namespace etac::codegen::kernels {

// The tunable constants of a matrix product, chosen by matmulTiles.
struct Tiles {
  int nr = 8;  // output columns per register block (a multiple of v unless N is smaller)
  int v = 8;   // vector width used on the columns
  int mr = 4;  // output rows per register block
  // Register blocks per column panel (packed weights only): all row tiles
  // sweep one panel of panel*nr columns (its K x panel*nr weights sized to
  // stay in L2) before the next; 0 = one panel of all columns.
  int panel = 0;
  // Parallel tasks per claim: each worker takes `group` neighbouring
  // (row tile, panel) tasks at once. A claim takes the thread pool's lock,
  // and tasks of a few microseconds made that lock 2 % of bench's run.
  int group = 1;
  // One parallel task per column panel (packed panels only), its row tiles
  // serial inside, instead of one per (row tile, panel). A panel's weights
  // then come from memory into one core's L2 once, and every row tile there
  // reuses them; split by row tiles, each core fetches every panel, and the
  // first tile of each claim waits on memory. Each layer's weights come
  // from memory, so that first tile is in every product of a model.
  bool panelTasks = false;
  bool packed = false;  // the blocks read packed panels (set by the kernel writer)
  // bf16 products (Precision::BF16, packed weights only; useBf16 sets them):
  // bf16 weights and activations, f32 accumulators. `pairs`: the weights
  // interleaved in k-pairs [N/nr][K/2][nr][2] and the block a sum over
  // (pair, K/2) that Halide lowers to vdpbf16ps (AVX512-BF16, K even);
  // otherwise the bf16 panels [N/nr][K][nr] are widened to f32 as they load.
  bool bf16 = false;
  bool pairs = false;
  int ku = 1;             // the K loop unrolled by ku (divides K)
  bool scheduled = true;  // false: leave the Funcs unscheduled for an autoscheduler
};

// The number of rows of a value of type `type` (all axes but the last), or
// -1 when one of them is dynamic.
int64_t staticRows(const TensorType &type);

// Tile sizes for a [rows, K] x [K, N] product (rows -1 = dynamic) on the
// target: by default as many accumulators as the family's vector registers
// allow, K unrolled by 4 where it divides, and column panels of at most half
// the family's L2 (assumed per core: 2 MiB on AVX-512 server parts, 1 MiB on
// AVX2 and NEON) of the panel's weights (`panelK` rows of them: 2K when two
// products share the panel). Each is a knob of `b`, named prefix + "vec"
// (lanes), "nvec" (native vectors per block row), "mr" (rows per block),
// "ku" (K unroll), "panel_kib" (the panel's weight budget; 0: one panel) and
// "panel_tasks" (Tiles::panelTasks: by default where every thread gets at
// least 4 panels, machineThreads) and "group" (Tiles::group: by
// default tasks of about 4 MFLOP, while at least 32 claims remain; a dynamic
// row count is taken as 8 row tiles; neither knob where there is a single
// row, so no parallel loop of row tiles).
Tiles matmulTiles(Builder &b, const std::string &prefix, int64_t n, int64_t rows, int64_t k, int64_t panelK);

// Sets t.bf16 / t.pairs for a product over K with packed weights: bf16
// where the kernel's precision says so, pairs where the target has bf16 dot
// products and K is even.
void useBf16(Builder &b, Tiles &t, int64_t k);

// Replaces operand i of `b` (a constant [K, N] matrix) by its column panels:
// a parameter of Halide dims (j: nr, k: K, p: ceil(N/nr)), zero past column
// N, registered as a PackedOperand that packs the constant. With t.bf16 the
// panels hold bf16 (rounded to nearest even); with t.pairs they are
// (i: 2, j: nr, k/2, p): the weights of k = 2*(k/2) + i side by side.
ImageParam packedPanels(Builder &b, size_t i, const Tiles &t);
// The same for a constant operand read as a [k, n] matrix: element (row r,
// column c) is the constant's flat element at(r, c) (Conv's filters
// [O, C, kh, kw] as [C kh kw, O]); `view` prefixes the layout's name.
ImageParam packedPanels(Builder &b, size_t i, const Tiles &t, int64_t k, int64_t n, const std::string &view,
                        std::function<int64_t(int64_t, int64_t)> at);

// The activations a(k, m) of a bf16 product: rounded to bf16 (to nearest
// even), as the products read them.
Func bf16Rows(const Func &a, const std::string &name);

// A register block reads its mr activation rows side by side. At a row
// stride of a multiple of 4 KiB (K = 1024 floats) all of them fall into one
// set of an L1 data cache of 64-byte lines and 64 sets (the x86 cores we
// target; not every ARM core), which has 8-12 ways, and evict each other.
// The knob prefix + "pad_a" (default off) copies each task's rows once into
// a buffer whose rows are one cache line longer (`ActivationRows`), so that
// consecutive rows fall into consecutive sets. On the Zen 5 host it measured
// within the noise of not copying, and 48 x 8 blocks (8 rows, knobs mr=8
// nvec=3), faster in etac_gemm_bench at K = 1024, made bench's dense run()
// about 20 % slower; both are left to `etac tune`.
struct ActivationRows {
  Func rows;      // what the blocks read: a(k, m), or its padded copy
  Func copy;      // the copy to schedule (undefined: none)
  int pad = 0;    // elements of padding per row of the copy
  int64_t k = 0;  // the row length
  // Computes the copy (if any) once per `task`, vectorised by v.
  void schedule(const Halide::LoopLevel &task, int v) const;
};
ActivationRows activationRows(Builder &b, const std::string &prefix, const Func &a, int64_t k, int elemBytes);

// A lowering pass the kernels with t.pairs need (added by useBf16 to the
// kernel's pipeline): Halide 14 matches vdpbf16ps only when the activation
// pair broadcast across the block's lanes is a widening cast of a bf16
// broadcast, but vectorisation leaves the cast inside the broadcast (its
// lossless_cast does not see through a broadcast of a vector). The pass
// moves such casts out of broadcasts; the values are the same.
Halide::Internal::IRMutator *makeBf16BroadcastPass();

// The panel view of an unpacked [K, N] operand, for weights that are not
// constants: wp(j, k, p) = w(p*nr + j, k), columns past N clamped.
Func panelView(const ImageParam &w, int64_t n, int nr, const std::string &name);

// acc(j, p, m) = bias(p*nr + j) (or 0) + sum_k a(k, m) * wp(j, k, p): the
// register block over packed panels, evaluated once per output block at `at`
// (one panel p, mr rows). `bias` must accept columns up to a multiple of nr.
// a and wp may be bf16 (widened to f32 in the product); with t.pairs, wp is
// the pair layout of packedPanels and the sum runs over (pair, k/2).
Func packedBlock(const std::string &name, const Func &a, const Func &wp, int k, const Func &bias,
                 const Tiles &t, const Halide::LoopLevel &at);

// acc(n, m) = bias(n) (or 0) + sum_k a(k, m) * w(n, k), scheduled as one
// register block per evaluation at `at` (k outermost, rows unrolled,
// columns vectorised and unrolled). `a` must tolerate rows past the end
// (rows are rounded up to mr): see clampedRows.
Func registerBlock(const std::string &name, const Func &a, const Func &w, int k, const Func &bias,
                   const Tiles &t, const Halide::LoopLevel &at);

// The rows of x (all Halide dims but 0) as one flattened index m, clamped to
// the last row so register blocks may read past the end: f(k, m). Where
// `exact` holds (wholeBlocks: no block reaches past the rows) they are read
// unclamped. The clamp, min(row, rows - 1) per row of a block, is not affine
// in the row, so LLVM computed the mr row addresses in vectors and moved
// them to scalar registers in every K step (about 20 extra instructions per
// 96 FMAs in the LLM's products, whose row count is dynamic).
Func clampedRows(const ImageParam &x, const TensorType &type, const std::string &name,
                 const Expr &exact = Expr());

// The condition under which scheduleRowsOut tiles the rows with whole blocks
// (row tiles shifted inwards), which then never read past the rows: the
// tiled rows (a dynamic count, or static ones fewer than mr) >= mr.
// Undefined where static rows fill whole blocks, or there are no rows
// (no specialisation).
Expr wholeBlocks(const TensorType &type, const ImageParam &x, int mr);

// The flattened row index of the row vars v[1..] of a value of type `type`
// read through `x`'s extents (dims of extent one are skipped).
Expr flatRow(const std::vector<Var> &v, const ImageParam &x, const TensorType &type);

// Makes `tasks` a parallel loop of claims of `group` tasks each (a serial
// loop inside); returns the var of one task.
Var parallelTasks(Halide::Stage s, const Var &tasks, int group);
// ", N tasks per claim" where a claim takes more than one, else "".
std::string claimText(int group);
// "row tiles parallel" (or "panels parallel") + claimText(t.group).
std::string parallelText(const Tiles &t);

// Schedules out(n, rows...) = acc(n, flatRow(...)) of IR type `type` (x:
// the operand whose extents give the rows): tiled nr x mr, columns
// vectorised, row tiles in parallel; a dynamic row count gets the tiled
// schedule specialised for at least mr rows. With packed panels the columns
// are split into panels outside the row tiles, and (panel, row tile) is the
// parallel loop.
struct RowLoops {
  Halide::LoopLevel block;  // one nr x mr output block
  // One row tile's loop: a parallel task (a row tile of a panel), or with
  // panel tasks one row tile inside its panel's task; root without rows.
  Halide::LoopLevel tile;
  bool mrRows = false;  // no block spans more than mr rows: see boundBlockRows
};
RowLoops scheduleRowsOut(Func out, const std::vector<Var> &v, const TensorType &type, const Tiles &t,
                         const ImageParam &x);

// Fixes the rows of a block's accumulators `acc` (packedBlock or
// registerBlock, computed at loops.block) at t.mr where no block spans more
// rows. Halide cannot always prove that itself, and then sizes the
// accumulators at run time, on the heap instead of in registers:
// - a row tile shifted inwards inside an image of the outer row dims
//   (bench's ViT: 256 patches in tiles of 12, the last shifted):
//   etac_gemm_bench 18x256,256,256 354-358 -> 420-434 GFLOP/s (18x252,
//   which 12 divides, ran at 430 already);
// - a dynamic row count (the LLM's text_len + 384 tokens), whose tiles are
//   shifted in one specialisation and guarded in the other.
void boundBlockRows(Func acc, const RowLoops &loops, const Tiles &t);

}  // namespace etac::codegen::kernels
