#include "EvalUtil.h"

#include "etac/ir/OpRegistry.h"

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
  if (axis < -rank || axis >= rank) fail(op.describe(), ": axis ", axis, " is out of range for rank ", rank);
  return axis < 0 ? axis + rank : axis;
}

// The result shapes of `op` on concrete operands: its type function, seeing
// every operand as a constant, gives static types (and checks the operands).
std::vector<std::vector<int64_t>> resultShapes(const Op &op, const std::vector<const Tensor *> &in) {
  const OpDef *def = OpRegistry::get().find(op.kind);
  check(def != nullptr, "unknown op '", op.kind, "'");
  InferContext c{op, {}, {}, {}};
  for (const Tensor *t : in) {
    c.inputTypes.push_back(t ? std::optional<TensorType>(t->type()) : std::nullopt);
    c.constInputs.push_back(t);
  }
  def->inferTypes(c);
  std::vector<std::vector<int64_t>> shapes;
  for (const TensorType &t : c.results) {
    check(t.isStatic(), "internal: the type function of ", op.kind, " gave ", t.str(),
          " for constant operands");
    std::vector<int64_t> s;
    for (const Dim &d : t.dims) s.push_back(d.value());
    shapes.push_back(std::move(s));
  }
  return shapes;
}

int64_t product(const std::vector<int64_t> &shape, size_t first, size_t last) {
  int64_t p = 1;
  for (size_t i = first; i < last; ++i) p *= shape[i];
  return p;
}

}  // namespace etac::eval
