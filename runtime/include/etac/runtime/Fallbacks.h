// Plain C++ implementations of the data-movement ops (Transpose, Concat,
// Slice, Gather, Positions, Split, copies) for generated code. They move
// memory and compute nothing, so they are not Halide kernels; generated code
// calls them for ops without a kernel. No allocation, no exceptions: a
// function that can fail on its data (an index out of range) returns false
// and leaves a message in `err`.
#pragma once

#include <cstddef>
#include <cstdint>

namespace etac::rt {

constexpr int kMaxRank = 8;

// A dense row-major tensor in memory the caller owns.
struct Buf {
  void *data;
  int rank;
  int64_t shape[kMaxRank];
  size_t elemSize;  // bytes per element
};

int64_t numel(const Buf &b);

// out = in with its dims permuted: out.shape[i] = in.shape[perm[i]].
void transpose(const Buf &in, const Buf &out, const int64_t *perm);

// out = the n inputs joined along `axis`.
void concat(const Buf *ins, int n, const Buf &out, int axis);

// out[i] = the pieces of `in` along `axis`, each of its out[i].shape[axis].
void split(const Buf &in, const Buf *outs, int n, int axis);

// ONNX Slice with constant starts/steps for `n` axes (ends are implied by
// out's shape, which the compiler computed from the IR type). Negative
// starts count from the end; starts are clamped like ONNX does.
void slice(const Buf &in, const Buf &out, const int64_t *starts, const int64_t *axes, const int64_t *steps,
           int n);

// ONNX Gather along `axis` with i64 (idxIs64) or i32 indices; negative
// indices count from the end. False if an index is out of range.
bool gather(const Buf &data, const Buf &indices, bool idxIs64, const Buf &out, int axis, char *err,
            size_t errLen);

// out (i64, n elements) = 0, 1, ..., n-1.
void positions(const Buf &out);

// out = in, element bytes copied (Identity or a graph output that aliases
// another buffer).
void copy(const Buf &in, const Buf &out);

}  // namespace etac::rt
