#include "KernelUtil.h"

namespace etac::eval {

std::vector<int64_t> stridesOf(const std::vector<int64_t> &shape) {
  std::vector<int64_t> s(shape.size(), 1);
  for (size_t i = shape.size(); i-- > 1;) s[i - 1] = s[i] * shape[i];
  return s;
}

std::vector<int64_t> broadcastShape(const std::vector<std::vector<int64_t>> &shapes) {
  size_t rank = 0;
  for (const auto &s : shapes) rank = std::max(rank, s.size());
  std::vector<int64_t> out(rank, 1);
  for (const auto &s : shapes) {
    size_t off = rank - s.size();
    for (size_t i = 0; i < s.size(); ++i) {
      int64_t &o = out[off + i];
      if (s[i] == o || s[i] == 1) continue;
      check(o == 1, "cannot broadcast dims ", o, " and ", s[i]);
      o = s[i];
    }
  }
  return out;
}

std::vector<int64_t> broadcastIndex(const std::vector<int64_t> &in, const std::vector<int64_t> &out) {
  int64_t n = checkedNumel(out);
  std::vector<int64_t> idx(n);
  size_t rank = out.size(), off = rank - in.size();
  // Stride of each output axis in the input (0 where the input broadcasts).
  std::vector<int64_t> inStrides = stridesOf(in), stride(rank, 0);
  for (size_t i = 0; i < in.size(); ++i) stride[off + i] = in[i] == 1 ? 0 : inStrides[i];
  std::vector<int64_t> counter(rank, 0);
  int64_t flat = 0;
  for (int64_t k = 0; k < n; ++k) {
    idx[k] = flat;
    for (size_t a = rank; a-- > 0;) {  // odometer increment
      flat += stride[a];
      if (++counter[a] < out[a]) break;
      flat -= stride[a] * out[a];
      counter[a] = 0;
    }
  }
  return idx;
}

int64_t normAxis(int64_t axis, int64_t rank, const Op &op) {
  if (axis < -rank || axis >= rank)
    fail(op.describe(), ": axis ", axis, " is out of range for rank ", rank);
  return axis < 0 ? axis + rank : axis;
}

}  // namespace etac::eval
