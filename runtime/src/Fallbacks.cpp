// Data movement for generated code: everything reduces to copying a
// strided view of the input into a dense output, with whole contiguous runs
// moved by memcpy.
#include "etac/runtime/Fallbacks.h"

#include <cstdio>
#include <cstring>

namespace etac::rt {

int64_t numel(const Buf &b) {
  int64_t n = 1;
  for (int i = 0; i < b.rank; ++i) n *= b.shape[i];
  return n;
}

namespace {

// Dense row-major strides (in elements) of a buffer.
void denseStrides(const Buf &b, int64_t *strides) {
  int64_t s = 1;
  for (int i = b.rank - 1; i >= 0; --i) {
    strides[i] = s;
    s *= b.shape[i];
  }
}

// out (dense) <- in at element offset `base` with per-out-dim strides
// `inStrides` (elements). The last dim is a memcpy when contiguous.
void gatherStrided(const Buf &out, const char *in, int64_t base, const int64_t *inStrides) {
  size_t es = out.elemSize;
  char *dst = static_cast<char *>(out.data);
  if (numel(out) == 0) return;
  if (out.rank == 0) {
    std::memcpy(dst, in + base * es, es);
    return;
  }
  int last = out.rank - 1;
  int64_t run = out.shape[last];
  bool contiguous = inStrides[last] == 1;
  int64_t idx[kMaxRank] = {0};
  int64_t rows = numel(out) / run;
  for (int64_t r = 0; r < rows; ++r) {
    int64_t off = base;
    for (int d = 0; d < last; ++d) off += idx[d] * inStrides[d];
    if (contiguous) {
      std::memcpy(dst, in + off * es, run * es);
    } else {
      for (int64_t k = 0; k < run; ++k) std::memcpy(dst + k * es, in + (off + k * inStrides[last]) * es, es);
    }
    dst += run * es;
    for (int d = last - 1; d >= 0; --d) {  // next row, odometer style
      if (++idx[d] < out.shape[d]) break;
      idx[d] = 0;
    }
  }
}

// Elements before / after `axis`.
int64_t outerOf(const Buf &b, int axis) {
  int64_t n = 1;
  for (int i = 0; i < axis; ++i) n *= b.shape[i];
  return n;
}
int64_t innerOf(const Buf &b, int axis) {
  int64_t n = 1;
  for (int i = axis + 1; i < b.rank; ++i) n *= b.shape[i];
  return n;
}

}  // namespace

void transpose(const Buf &in, const Buf &out, const int64_t *perm) {
  int64_t inStrides[kMaxRank], strides[kMaxRank];
  denseStrides(in, inStrides);
  for (int i = 0; i < out.rank; ++i) strides[i] = inStrides[perm[i]];
  gatherStrided(out, static_cast<const char *>(in.data), 0, strides);
}

void concat(const Buf *ins, int n, const Buf &out, int axis) {
  size_t es = out.elemSize;
  int64_t outer = outerOf(out, axis), outRow = out.shape[axis] * innerOf(out, axis) * es;
  int64_t at = 0;  // byte offset of the current input within an output row
  for (int i = 0; i < n; ++i) {
    int64_t row = ins[i].shape[axis] * innerOf(ins[i], axis) * es;
    const char *src = static_cast<const char *>(ins[i].data);
    char *dst = static_cast<char *>(out.data) + at;
    for (int64_t o = 0; o < outer; ++o) std::memcpy(dst + o * outRow, src + o * row, row);
    at += row;
  }
}

void split(const Buf &in, const Buf *outs, int n, int axis) {
  size_t es = in.elemSize;
  int64_t outer = outerOf(in, axis), inRow = in.shape[axis] * innerOf(in, axis) * es;
  int64_t at = 0;
  for (int i = 0; i < n; ++i) {
    int64_t row = outs[i].shape[axis] * innerOf(outs[i], axis) * es;
    const char *src = static_cast<const char *>(in.data) + at;
    char *dst = static_cast<char *>(outs[i].data);
    for (int64_t o = 0; o < outer; ++o) std::memcpy(dst + o * row, src + o * inRow, row);
    at += row;
  }
}

void slice(const Buf &in, const Buf &out, const int64_t *starts, const int64_t *axes, const int64_t *steps,
           int n) {
  int64_t strides[kMaxRank];
  denseStrides(in, strides);
  int64_t base = 0;
  for (int i = 0; i < n; ++i) {
    int a = static_cast<int>(axes[i] < 0 ? axes[i] + in.rank : axes[i]);
    int64_t dim = in.shape[a], s = starts[i];
    if (s < 0) s += dim;
    // ONNX clamps starts to [0, dim] going forward, [0, dim-1] going back.
    int64_t hi = steps[i] > 0 ? dim : dim - 1;
    s = s < 0 ? 0 : s > hi ? hi : s;
    base += s * strides[a];
    strides[a] *= steps[i];
  }
  gatherStrided(out, static_cast<const char *>(in.data), base, strides);
}

bool gather(const Buf &data, const Buf &indices, bool idxIs64, const Buf &out, int axis, char *err,
            size_t errLen) {
  size_t es = data.elemSize;
  int64_t outer = outerOf(data, axis), dim = data.shape[axis], inner = innerOf(data, axis) * es;
  int64_t nIdx = numel(indices);
  const char *src = static_cast<const char *>(data.data);
  char *dst = static_cast<char *>(out.data);
  for (int64_t j = 0; j < nIdx; ++j) {  // check first: never read out of bounds
    int64_t k = idxIs64 ? static_cast<const int64_t *>(indices.data)[j]
                        : static_cast<const int32_t *>(indices.data)[j];
    if (k < -dim || k >= dim) {
      std::snprintf(err, errLen, "Gather index %lld out of range [%lld, %lld)", static_cast<long long>(k),
                    static_cast<long long>(-dim), static_cast<long long>(dim));
      return false;
    }
  }
  for (int64_t o = 0; o < outer; ++o)
    for (int64_t j = 0; j < nIdx; ++j) {
      int64_t k = idxIs64 ? static_cast<const int64_t *>(indices.data)[j]
                          : static_cast<const int32_t *>(indices.data)[j];
      if (k < 0) k += dim;
      std::memcpy(dst, src + (o * dim + k) * inner, inner);
      dst += inner;
    }
  return true;
}

void positions(const Buf &out) {
  int64_t *p = static_cast<int64_t *>(out.data);
  for (int64_t i = 0, n = numel(out); i < n; ++i) p[i] = i;
}

void copy(const Buf &in, const Buf &out) {
  if (in.data != out.data) std::memmove(out.data, in.data, numel(out) * out.elemSize);
}

}  // namespace etac::rt
