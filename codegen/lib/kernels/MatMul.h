// The register-blocked matrix product shared by Linear and SwiGLU: the
// operand rows are flattened (all axes but the last form one row index), and
// an accumulator tile of nr columns x mr rows stays in registers while the
// contraction runs over K.
#pragma once

#include "KernelUtil.h"

namespace etac::codegen::kernels {

struct Tiles {
  int nr = 8;  // output columns per register block (a multiple of v unless N is smaller)
  int v = 8;   // vector width used on the columns
  int mr = 4;  // output rows per register block
};

// The number of rows of a value of type `type` (all axes but the last), or
// -1 when one of them is dynamic.
int64_t staticRows(const TensorType &type);

// Tile sizes for N output columns and `rows` rows (-1 = dynamic) on the
// target: as many accumulators as the family's vector registers allow.
Tiles matmulTiles(int64_t n, int64_t rows, TargetFamily f, int vec);

// acc(n, m) = bias(n) (or 0) + sum_k a(k, m) * w(n, k), scheduled as one
// register block per evaluation at `at` (k outermost, rows unrolled,
// columns vectorised and unrolled). `a` must tolerate rows past the end
// (rows are rounded up to mr): see clampedRows.
Func registerBlock(const std::string &name, const Func &a, const Func &w, int k, const Func &bias, const Tiles &t,
                   const Halide::LoopLevel &at);

// The rows of x (all Halide dims but 0) as one flattened index m, clamped to
// the last row so register blocks may read past the end: f(k, m).
Func clampedRows(const ImageParam &x, const TensorType &type, const std::string &name);

// The flattened row index of the row vars v[1..] of a value of type `type`
// read through `x`'s extents (dims of extent one are skipped).
Expr flatRow(const std::vector<Var> &v, const ImageParam &x, const TensorType &type);

// Schedules out(n, rows...) = acc(n, flatRow(...)) of IR type `type` (x:
// the operand whose extents give the rows): tiled nr x mr, columns
// vectorised, row tiles in parallel; a dynamic row count gets the tiled
// schedule specialised for at least mr rows.
struct RowLoops {
  Halide::LoopLevel block;    // one nr x mr output block
  Halide::LoopLevel rowTile;  // one tile of mr rows, all columns (root if there are no rows)
};
RowLoops scheduleRowsOut(Func out, const std::vector<Var> &v, const TensorType &type, const Tiles &t,
                         const ImageParam &x);

}  // namespace etac::codegen::kernels
