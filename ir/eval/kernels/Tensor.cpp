// Evaluator kernels of the data-movement ops. Each kernel takes its result
// shapes from the op's type function run on the concrete operands
// (resultShapes), so shape rules and their checks live in one place and a
// kernel only moves elements. Most kernels move elements by their byte size,
// whatever their type.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <type_traits>

#include "EvalUtil.h"
#include "OpUtil.h"
#include "etac/ir/OpRegistry.h"

namespace etac {

namespace eval {

namespace {

// Calls f(E{}) with E the unsigned integer type of the element size of `dt`:
// moving elements does not need to know what they are.
template <typename F>
decltype(auto) bySize(DType dt, F &&f) {
  switch (dtypeSize(dt)) {
    case 1:
      return f(uint8_t{});
    case 2:
      return f(uint16_t{});
    case 4:
      return f(uint32_t{});
    case 8:
      return f(uint64_t{});
  }
  fail("internal: element size ", dtypeSize(dt));
}

Tensor copyOf(const Tensor &t) {
  return t.castTo(t.dtype());
}

// An index into a dim of size n, negative counting from the end.
int64_t normIndex(int64_t i, int64_t n) {
  check(i >= -n && i < n, "index ", i, " is out of range for a dim of size ", n);
  return i < 0 ? i + n : i;
}

// Calls f(i, offset, coord) for every element of `shape` in row-major order,
// with offset = sum(coord[k] * strides[k]).
template <typename F>
void forEachCoord(const Shape &shape, const Shape &strides, F &&f) {
  int64_t n = checkedNumel(shape);
  Shape coord(shape.size(), 0);
  int64_t off = 0;
  for (int64_t i = 0; i < n; ++i) {
    f(i, off, coord);
    for (size_t k = shape.size(); k-- > 0;) {
      off += strides[k];
      if (++coord[k] < shape[k]) break;
      off -= strides[k] * shape[k];
      coord[k] = 0;
    }
  }
}

// ---- gathers by per-dim offset tables ----
//
// Transpose, Slice, Expand, Tile, Pad and the depth/space shuffles all build
// each result element from one source element whose offset is a sum of one
// term per result dim: table[k][i] for coordinate i of dim k.

// Marks a coordinate that reads no source element (padding). Far below any
// real offset, so that a sum containing it stays negative.
constexpr int64_t kOutside = INT64_MIN / 256;

using OffsetTables = std::vector<Shape>;

// i -> (start + i*step) * stride, for i in [0, n).
Shape stridedTable(int64_t n, int64_t start, int64_t step, int64_t stride) {
  Shape t(n);
  for (int64_t i = 0; i < n; ++i) t[i] = (start + i * step) * stride;
  return t;
}

// The tensor of shape `shape` whose element at (i0, i1, ...) is src's element
// at offset tables[0][i0] + tables[1][i1] + ..., or `fill` (one element of
// src's type; zero if null) where that offset is negative.
Tensor gatherByTables(const Tensor &src, const Shape &shape, const OffsetTables &tables,
                      const Tensor *fill = nullptr) {
  Tensor out(src.dtype(), shape);
  if (out.numel() == 0) return out;
  bySize(src.dtype(), [&](auto tag) {
    using E = decltype(tag);
    E pad{};
    if (fill) std::memcpy(&pad, fill->raw(), sizeof(E));
    const E *s = src.data<E>();
    E *d = out.data<E>();
    size_t rank = shape.size();
    if (rank == 0) {
      d[0] = s[0];
      return;
    }
    const Shape &inner = tables[rank - 1];
    int64_t len = shape[rank - 1], n = out.numel();
    Shape idx(rank - 1, 0);
    int64_t base = 0;
    for (size_t k = 0; k + 1 < rank; ++k) base += tables[k][0];
    for (int64_t o = 0; o < n; o += len) {
      for (int64_t i = 0; i < len; ++i) {
        int64_t off = base + inner[i];
        d[o + i] = off >= 0 ? s[off] : pad;
      }
      for (size_t k = rank - 1; k-- > 0;) {  // odometer over the outer dims
        base -= tables[k][idx[k]];
        if (++idx[k] < shape[k]) {
          base += tables[k][idx[k]];
          break;
        }
        idx[k] = 0;
        base += tables[k][0];
      }
    }
  });
  return out;
}

EvalResults transposeKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  Shape shape = resultShapes(op, in)[0];
  Shape perm(x.rank());
  std::iota(perm.rbegin(), perm.rend(), 0);
  perm = op.getInts("perm", perm);
  Shape strides = stridesOf(x.shape());
  OffsetTables t;
  for (size_t k = 0; k < shape.size(); ++k) t.push_back(stridedTable(shape[k], 0, 1, strides[perm[k]]));
  return {gatherByTables(x, shape, t)};
}

EvalResults sliceKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  Shape shape = resultShapes(op, in)[0];
  Shape starts = in[1]->toInts(), ends = in[2]->toInts();
  Shape axes(starts.size()), steps(starts.size(), 1);
  std::iota(axes.begin(), axes.end(), 0);
  if (in.size() > 3 && in[3]) axes = in[3]->toInts();
  if (in.size() > 4 && in[4]) steps = in[4]->toInts();
  Shape strides = stridesOf(x.shape());
  OffsetTables t;
  for (size_t k = 0; k < x.rank(); ++k) t.push_back(stridedTable(shape[k], 0, 1, strides[k]));
  for (size_t i = 0; i < axes.size(); ++i) {
    int64_t a = normAxis(axes[i], x.rank(), op);
    auto [start, len] = ops::sliceBounds(Dim(x.dim(a)), starts[i], ends[i], steps[i]);
    t[a] = stridedTable(len.value(), start.value(), steps[i], strides[a]);
  }
  return {gatherByTables(x, shape, t)};
}

EvalResults expandKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  Shape shape = resultShapes(op, in)[0];
  Shape strides = stridesOf(x.shape());
  size_t lead = shape.size() - x.rank();
  OffsetTables t;
  for (size_t k = 0; k < shape.size(); ++k) {
    bool broadcast = k < lead || x.dim(k - lead) == 1;
    t.push_back(stridedTable(shape[k], 0, broadcast ? 0 : 1, broadcast ? 0 : strides[k - lead]));
  }
  return {gatherByTables(x, shape, t)};
}

EvalResults tileKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  Shape shape = resultShapes(op, in)[0];
  Shape strides = stridesOf(x.shape());
  OffsetTables t(shape.size());
  for (size_t k = 0; k < shape.size(); ++k)
    for (int64_t i = 0; i < shape[k]; ++i) t[k].push_back(i % x.dim(k) * strides[k]);
  return {gatherByTables(x, shape, t)};
}

// Source coordinate of padded coordinate j of a dim of size n.
int64_t padSource(const std::string &mode, int64_t j, int64_t n) {
  if (j >= 0 && j < n) return j;
  if (mode == "constant") return -1;
  check(n > 0, "cannot pad an empty dim in ", mode, " mode");
  if (mode == "edge") return std::clamp<int64_t>(j, 0, n - 1);
  if (n == 1) return 0;
  int64_t period = 2 * (n - 1), m = ((j % period) + period) % period;  // reflect
  return m < n ? m : period - m;
}

EvalResults padKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  Shape shape = resultShapes(op, in)[0];
  Shape pads = in[1]->toInts();
  std::string mode = op.getString("mode", "constant");
  Shape strides = stridesOf(x.shape());
  OffsetTables t(shape.size());
  for (size_t k = 0; k < shape.size(); ++k)
    for (int64_t i = 0; i < shape[k]; ++i) {
      int64_t j = padSource(mode, i - pads[k], x.dim(k));
      t[k].push_back(j < 0 ? kOutside : j * strides[k]);
    }
  const Tensor *fill = in.size() > 2 ? in[2] : nullptr;
  return {gatherByTables(x, shape, t, fill)};
}

// DepthToSpace and SpaceToDepth: result coordinates split into (coarse,
// block) parts that map separably onto source channel and space offsets.
EvalResults depthToSpaceKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  Shape shape = resultShapes(op, in)[0];
  int64_t b = op.getInt("blocksize"), c = shape[1];
  bool dcr = op.getString("mode", "DCR") == "DCR";
  Shape s = stridesOf(x.shape());
  // Source channel: DCR (bh*b + bw)*c + ch, CRD ch*b*b + bh*b + bw.
  int64_t chStride = dcr ? 1 : b * b, bhStride = dcr ? b * c : b, bwStride = dcr ? c : 1;
  OffsetTables t(4);
  t[0] = stridedTable(shape[0], 0, 1, s[0]);
  t[1] = stridedTable(c, 0, chStride, s[1]);
  for (int64_t i = 0; i < shape[2]; ++i) t[2].push_back(i / b * s[2] + i % b * bhStride * s[1]);
  for (int64_t i = 0; i < shape[3]; ++i) t[3].push_back(i / b * s[3] + i % b * bwStride * s[1]);
  return {gatherByTables(x, shape, t)};
}

EvalResults spaceToDepthKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  Shape shape = resultShapes(op, in)[0];
  int64_t b = op.getInt("blocksize"), c = x.dim(1);
  Shape s = stridesOf(x.shape());
  // Result channel (bh*b + bw)*c + ch reads x[n, ch, h*b + bh, w*b + bw].
  OffsetTables t(4);
  t[0] = stridedTable(shape[0], 0, 1, s[0]);
  for (int64_t i = 0; i < shape[1]; ++i) t[1].push_back(i % c * s[1] + i / (b * c) * s[2] + i / c % b * s[3]);
  t[2] = stridedTable(shape[2], 0, b, s[2]);
  t[3] = stridedTable(shape[3], 0, b, s[3]);
  return {gatherByTables(x, shape, t)};
}

// ---- block copies ----

// Concat and Split move rows: around an axis, each part is `outer` rows of
// dim(axis) * inner contiguous elements.
EvalResults concatKernel(const Op &op, const Args &in) {
  Shape shape = resultShapes(op, in)[0];
  int64_t axis = normAxis(op.getInt("axis"), shape.size(), op);
  Tensor out(in[0]->dtype(), shape);
  int64_t outer = product(shape, 0, axis);
  auto *dst = static_cast<char *>(out.raw());
  for (int64_t o = 0; o < outer; ++o)
    for (const Tensor *t : in) {
      size_t row = t->nbytes() / outer;
      std::memcpy(dst, static_cast<const char *>(t->raw()) + o * row, row);
      dst += row;
    }
  return {out};
}

EvalResults splitKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  int64_t axis = normAxis(op.getInt("axis", 0), x.rank(), op);
  EvalResults outs;
  for (const Shape &s : resultShapes(op, in)) outs.emplace_back(x.dtype(), s);
  int64_t outer = product(x.shape(), 0, axis);
  auto *src = static_cast<const char *>(x.raw());
  for (int64_t o = 0; o < outer; ++o)
    for (Tensor &t : outs) {
      size_t row = t.nbytes() / outer;
      std::memcpy(static_cast<char *>(t.raw()) + o * row, src, row);
      src += row;
    }
  return outs;
}

// ---- gathers and scatters by index ----

EvalResults gatherKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  Shape shape = resultShapes(op, in)[0];
  int64_t axis = normAxis(op.getInt("axis", 0), x.rank(), op);
  int64_t outer = product(x.shape(), 0, axis), n = x.dim(axis);
  size_t slice = product(x.shape(), axis + 1, x.rank()) * dtypeSize(x.dtype());
  Shape idx = in[1]->toInts();
  for (int64_t &i : idx) i = normIndex(i, n);
  Tensor out(x.dtype(), shape);
  auto *dst = static_cast<char *>(out.raw());
  auto *src = static_cast<const char *>(x.raw());
  for (int64_t o = 0; o < outer; ++o)
    for (int64_t i : idx) {
      std::memcpy(dst, src + (o * n + i) * slice, slice);
      dst += slice;
    }
  return {out};
}

// GatherElements / ScatterElements: off the axis, index coordinates address
// the data directly, so they must stay within it.
void checkIndicesFit(const Tensor &indices, const Tensor &x, int64_t axis) {
  for (size_t a = 0; a < x.rank(); ++a)
    check(static_cast<int64_t>(a) == axis || indices.dim(a) <= x.dim(a), "indices ", indices.type().str(),
          " exceed data ", x.type().str(), " off axis ", axis);
}

EvalResults gatherElementsKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0], &indices = *in[1];
  resultShapes(op, in);  // checks
  int64_t axis = normAxis(op.getInt("axis", 0), x.rank(), op);
  checkIndicesFit(indices, x, axis);
  Shape strides = stridesOf(x.shape()), idx = indices.toInts();
  int64_t axisStride = strides[axis], n = x.dim(axis);
  strides[axis] = 0;  // the axis coordinate comes from the index
  Tensor out(x.dtype(), indices.shape());
  bySize(x.dtype(), [&](auto tag) {
    using E = decltype(tag);
    const E *s = x.data<E>();
    E *d = out.data<E>();
    forEachCoord(indices.shape(), strides, [&](int64_t i, int64_t off, const Shape &) {
      d[i] = s[off + normIndex(idx[i], n) * axisStride];
    });
  });
  return {out};
}

EvalResults gatherNDKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0], &indices = *in[1];
  Shape shape = resultShapes(op, in)[0];
  int64_t b = op.getInt("batch_dims", 0), q = indices.rank(), k = indices.dim(q - 1);
  int64_t batches = product(indices.shape(), 0, b);
  int64_t tuples = product(indices.shape(), b, q - 1);  // per batch
  int64_t batchStride = product(x.shape(), b, x.rank());
  size_t esize = dtypeSize(x.dtype());
  size_t slice = product(x.shape(), b + k, x.rank()) * esize;
  Shape strides = stridesOf(x.shape()), idx = indices.toInts();
  Tensor out(x.dtype(), shape);
  auto *dst = static_cast<char *>(out.raw());
  auto *src = static_cast<const char *>(x.raw());
  for (int64_t bt = 0; bt < batches; ++bt)
    for (int64_t t = 0; t < tuples; ++t) {
      const int64_t *tuple = &idx[(bt * tuples + t) * k];
      int64_t off = bt * batchStride;
      for (int64_t j = 0; j < k; ++j) off += normIndex(tuple[j], x.dim(b + j)) * strides[b + j];
      std::memcpy(dst, src + off * esize, slice);
      dst += slice;
    }
  return {out};
}

enum class Reduction { None, Add, Mul, Max, Min };

Reduction reductionOf(const Op &op) {
  std::string r = op.getString("reduction", "none");
  if (r == "add") return Reduction::Add;
  if (r == "mul") return Reduction::Mul;
  if (r == "max") return Reduction::Max;
  if (r == "min") return Reduction::Min;
  return Reduction::None;
}

template <typename T>
void combine(T &dst, T v, Reduction r) {
  switch (r) {
    case Reduction::None:
      dst = v;
      break;
    case Reduction::Add:
      dst = static_cast<T>(dst + v);
      break;
    case Reduction::Mul:
      dst = static_cast<T>(dst * v);
      break;
    case Reduction::Max:
      dst = std::max(dst, v);
      break;
    case Reduction::Min:
      dst = std::min(dst, v);
      break;
  }
}

EvalResults scatterNDKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0], &indices = *in[1], &updates = *in[2];
  resultShapes(op, in);  // checks
  Reduction red = reductionOf(op);
  int64_t q = indices.rank(), k = indices.dim(q - 1), tuples = product(indices.shape(), 0, q - 1);
  int64_t slice = product(x.shape(), k, x.rank());
  check(updates.numel() == tuples * slice, "updates ", updates.type().str(), " do not match data ",
        x.type().str(), " and indices ", indices.type().str());
  Shape strides = stridesOf(x.shape()), idx = indices.toInts();
  Tensor out = copyOf(x);
  dispatch(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    T *d = out.data<T>();
    const T *u = updates.data<T>();
    for (int64_t t = 0; t < tuples; ++t) {
      int64_t off = 0;
      for (int64_t j = 0; j < k; ++j) off += normIndex(idx[t * k + j], x.dim(j)) * strides[j];
      for (int64_t e = 0; e < slice; ++e) combine(d[off + e], u[t * slice + e], red);
    }
  });
  return {out};
}

EvalResults scatterElementsKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0], &indices = *in[1], &updates = *in[2];
  resultShapes(op, in);  // checks
  check(indices.shape() == updates.shape(), "indices and updates must have the same shape");
  Reduction red = reductionOf(op);
  int64_t axis = normAxis(op.getInt("axis", 0), x.rank(), op);
  checkIndicesFit(indices, x, axis);
  Shape strides = stridesOf(x.shape()), idx = indices.toInts();
  int64_t axisStride = strides[axis], n = x.dim(axis);
  strides[axis] = 0;  // the axis coordinate comes from the index
  Tensor out = copyOf(x);
  dispatch(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    T *d = out.data<T>();
    const T *u = updates.data<T>();
    forEachCoord(indices.shape(), strides, [&](int64_t i, int64_t off, const Shape &) {
      combine(d[off + normIndex(idx[i], n) * axisStride], u[i], red);
    });
  });
  return {out};
}

// ---- value-dependent ops ----

EvalResults topKKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  Shape shape = resultShapes(op, in)[0];
  int64_t axis = normAxis(op.getInt("axis", -1), x.rank(), op);
  int64_t k = shape[axis], n = x.dim(axis);
  int64_t outer = product(x.shape(), 0, axis), inner = product(x.shape(), axis + 1, x.rank());
  bool largest = op.getInt("largest", 1) != 0;
  Tensor values(x.dtype(), shape), indices(DType::I64, shape);
  dispatch(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    // NaN ranks above every number, so the order is strict and weak.
    auto greater = [](T a, T b) {
      if constexpr (std::is_floating_point_v<T>) {
        if (std::isnan(a) || std::isnan(b)) return !std::isnan(b);
      }
      return a > b;
    };
    const T *src = x.data<T>();
    T *v = values.data<T>();
    int64_t *ix = indices.data<int64_t>();
    Shape order(n);
    for (int64_t o = 0; o < outer; ++o)
      for (int64_t i = 0; i < inner; ++i) {
        const T *lane = src + o * n * inner + i;
        std::iota(order.begin(), order.end(), 0);
        // Ties go to the lower index (ONNX), for both largest and smallest.
        std::partial_sort(order.begin(), order.begin() + k, order.end(), [&](int64_t a, int64_t b) {
          T va = lane[a * inner], vb = lane[b * inner];
          if (largest ? greater(va, vb) : greater(vb, va)) return true;
          if (largest ? greater(vb, va) : greater(va, vb)) return false;
          return a < b;
        });
        for (int64_t j = 0; j < k; ++j) {
          int64_t at = (o * k + j) * inner + i;
          v[at] = lane[order[j] * inner];
          ix[at] = order[j];
        }
      }
  });
  return {values, indices};
}

EvalResults nonZeroKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  Shape coords;  // coordinates of the non-zero elements, one after another
  dispatch(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    const T *s = x.data<T>();
    forEachCoord(x.shape(), stridesOf(x.shape()), [&](int64_t i, int64_t, const Shape &coord) {
      if (s[i] != T(0)) coords.insert(coords.end(), coord.begin(), coord.end());
    });
  });
  int64_t r = x.rank(), count = r ? coords.size() / r : (x.numel() && x.getDouble(0) != 0);
  Tensor out(DType::I64, {r, count});
  for (int64_t j = 0; j < count; ++j)
    for (int64_t a = 0; a < r; ++a) out.data<int64_t>()[a * count + j] = coords[j * r + a];
  return {out};
}

EvalResults rangeKernel(const Op &op, const Args &in) {
  int64_t n = ops::rangeLength(*in[0], *in[1], *in[2]);
  Tensor out(in[0]->dtype(), {n});
  dispatch(out.dtype(), [&](auto tag) {
    using T = decltype(tag);
    T start = in[0]->data<T>()[0], delta = in[2]->data<T>()[0];
    for (int64_t i = 0; i < n; ++i) out.data<T>()[i] = static_cast<T>(start + static_cast<T>(i) * delta);
  });
  return {out};
}

// ---- constructors and metadata ----

EvalResults constantOfShapeKernel(const Op &op, const Args &in) {
  Tensor value = op.hasAttr("value") ? op.getTensor("value") : Tensor::scalar(DType::F32, 0);
  Tensor out(value.dtype(), resultShapes(op, in)[0]);
  bySize(value.dtype(), [&](auto tag) {
    using E = decltype(tag);
    std::fill_n(out.data<E>(), out.numel(), value.data<E>()[0]);
  });
  return {out};
}

EvalResults eyeLikeKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  resultShapes(op, in);  // checks
  Tensor out(op.hasAttr("dtype") ? op.getType("dtype") : x.dtype(), x.shape());
  int64_t rows = x.dim(0), cols = x.dim(1), k = op.getInt("k", 0);
  for (int64_t i = 0; i < rows; ++i)
    if (i + k >= 0 && i + k < cols) out.setDouble(i * cols + i + k, 1.0);
  return {out};
}

EvalResults oneHotKernel(const Op &op, const Args &in) {
  const Tensor &indices = *in[0], &values = *in[2];
  Shape shape = resultShapes(op, in)[0];
  int64_t axis = normAxis(op.getInt("axis", -1), shape.size(), op), depth = shape[axis];
  int64_t outer = product(shape, 0, axis), inner = product(shape, axis + 1, shape.size());
  Shape idx = indices.toInts();
  Tensor out(values.dtype(), shape);
  bySize(values.dtype(), [&](auto tag) {
    using E = decltype(tag);
    E off = values.data<E>()[0], on = values.data<E>()[1];
    E *d = out.data<E>();
    for (int64_t o = 0; o < outer; ++o)
      for (int64_t j = 0; j < depth; ++j)
        for (int64_t i = 0; i < inner; ++i) {
          int64_t v = idx[o * inner + i];
          if (v < 0) v += depth;  // out-of-range indices give all-off rows
          d[(o * depth + j) * inner + i] = v == j ? on : off;
        }
  });
  return {out};
}

EvalResults triluKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  resultShapes(op, in);  // checks
  bool upper = op.getInt("upper", 1) != 0;
  int64_t k = in.size() > 1 && in[1] ? in[1]->getInt(0) : 0;
  int64_t rows = x.dim(x.rank() - 2), cols = x.dim(x.rank() - 1);
  Tensor out = copyOf(x);
  if (out.numel() == 0) return {out};
  bySize(x.dtype(), [&](auto tag) {
    using E = decltype(tag);
    E *d = out.data<E>();
    for (int64_t m = 0; m < x.numel(); m += rows * cols)
      for (int64_t i = 0; i < rows; ++i)
        for (int64_t j = 0; j < cols; ++j)
          if (upper ? j - i < k : j - i > k) d[m + i * cols + j] = E{};
  });
  return {out};
}

EvalResults shapeKernel(const Op &op, const Args &in) {
  auto [start, end] = ops::shapeOpRange(op, in[0]->rank());
  Shape dims(in[0]->shape().begin() + start, in[0]->shape().begin() + end);
  return {Tensor::fromVector(DType::I64, {static_cast<int64_t>(dims.size())}, dims)};
}

EvalResults sizeKernel(const Op &op, const Args &in) {
  return {Tensor::scalar(DType::I64, static_cast<double>(in[0]->numel()))};
}

// The views (Reshape, Flatten, Squeeze, Unsqueeze, Identity): the same elements, shared.
EvalResults reshapeLikeKernel(const Op &op, const Args &in) {
  return {in[0]->reshaped(resultShapes(op, in)[0])};
}

}  // namespace
}  // namespace eval

void registerTensorKernels(EvalKernelRegistry &r) {
  using namespace eval;
  r.add("Constant", [](const Op &op, const Args &) { return EvalResults{op.getTensor("value")}; });
  // The views (OpTrait kView: Reshape, Identity, ...): the same elements, reshaped.
  for (const std::string &op : OpRegistry::get().names())
    if (OpRegistry::get().find(op)->has(kView)) r.add(op, reshapeLikeKernel);
  r.add("Transpose", transposeKernel);
  r.add("Concat", concatKernel);
  r.add("Slice", sliceKernel);
  r.add("Split", splitKernel);
  r.add("Gather", gatherKernel);
  r.add("GatherElements", gatherElementsKernel);
  r.add("GatherND", gatherNDKernel);
  r.add("Expand", expandKernel);
  r.add("Shape", shapeKernel);
  r.add("Size", sizeKernel);
  r.add("ConstantOfShape", constantOfShapeKernel);
  r.add("Range", rangeKernel);
  r.add("Tile", tileKernel);
  r.add("Trilu", triluKernel);
  r.add("Pad", padKernel);
  r.add("TopK", topKKernel);
  r.add("EyeLike", eyeLikeKernel);
  r.add("OneHot", oneHotKernel);
  r.add("ScatterND", scatterNDKernel);
  r.add("ScatterElements", scatterElementsKernel);
  r.add("NonZero", nonZeroKernel);
  r.add("DepthToSpace", depthToSpaceKernel);
  r.add("SpaceToDepth", spaceToDepthKernel);
}

}  // namespace etac
