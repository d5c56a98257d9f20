// Evaluator kernels of the neural-network ops. Matrix products (MatMul,
// Gemm, and Conv through im2col) go through Eigen; the rest are plain loops.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <type_traits>

#include "EvalUtil.h"
#include "OpUtil.h"

namespace etac {

namespace eval {

namespace {

// dispatch() without bool, which no op here accepts.
template <typename F>
void dispatchNumeric(DType dt, F &&f) {
  dispatch(dt, [&](auto tag) {
    if constexpr (std::is_same_v<decltype(tag), bool>)
      fail("bool operands are not supported");
    else
      f(tag);
  });
}

template <typename T>
using RowMatrix = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <typename T>
Eigen::Map<const RowMatrix<T>> matrix(const T *p, int64_t rows, int64_t cols) {
  return {p, rows, cols};
}
template <typename T>
Eigen::Map<RowMatrix<T>> matrix(T *p, int64_t rows, int64_t cols) {
  return {p, rows, cols};
}

// `t` in the element type of `like` (per-channel operands may have a float
// type of their own; the kernels compute in one).
Tensor as(const Tensor &t, const Tensor &like) {
  return t.dtype() == like.dtype() ? t : t.castTo(like.dtype());
}

// ---- matrix products ----

EvalResults matMulKernel(const Op &op, const Args &in) {
  const Tensor &a = *in[0], &b = *in[1];
  Tensor out(a.dtype(), resultShapes(op, in)[0]);
  // 1-D operands are a row (left) or a column (right) vector.
  Shape aShape = a.shape(), bShape = b.shape();
  if (aShape.size() == 1) aShape.insert(aShape.begin(), 1);
  if (bShape.size() == 1) bShape.push_back(1);
  int64_t m = aShape[aShape.size() - 2], k = aShape.back(), n = bShape.back();
  Shape aBatch(aShape.begin(), aShape.end() - 2), bBatch(bShape.begin(), bShape.end() - 2);
  Shape batch = broadcastShape({aBatch, bBatch});
  if (checkedNumel(bBatch) == 1 && aBatch == batch) {  // one B for all (a linear layer): stack A's rows
    m *= checkedNumel(batch);
    aBatch = bBatch = batch = {};
  }
  Shape ai = broadcastIndex(aBatch, batch), bi = broadcastIndex(bBatch, batch);
  dispatchNumeric(a.dtype(), [&](auto tag) {
    using T = decltype(tag);
    for (size_t i = 0; i < ai.size(); ++i)
      matrix(out.data<T>() + i * m * n, m, n).noalias() =
          matrix(a.data<T>() + ai[i] * m * k, m, k) * matrix(b.data<T>() + bi[i] * k * n, k, n);
  });
  return {out};
}

EvalResults gemmKernel(const Op &op, const Args &in) {
  const Tensor &a = *in[0], &b = *in[1];
  const Tensor *c = in.size() > 2 ? in[2] : nullptr;
  Shape shape = resultShapes(op, in)[0];
  bool ta = op.getInt("transA", 0) != 0, tb = op.getInt("transB", 0) != 0;
  double alpha = op.getFloat("alpha", 1.0), beta = op.getFloat("beta", 1.0);
  Tensor out(a.dtype(), shape);
  int64_t m = shape[0], n = shape[1];
  dispatchNumeric(a.dtype(), [&](auto tag) {
    using T = decltype(tag);
    auto am = matrix(a.data<T>(), a.dim(0), a.dim(1));
    auto bm = matrix(b.data<T>(), b.dim(0), b.dim(1));
    auto y = matrix(out.data<T>(), m, n);
    auto multiply = [&](const auto &lhs, const auto &rhs) { y.noalias() = lhs * rhs; };
    if (ta && tb)
      multiply(am.transpose(), bm.transpose());
    else if (ta)
      multiply(am.transpose(), bm);
    else if (tb)
      multiply(am, bm.transpose());
    else
      multiply(am, bm);
    if (alpha != 1.0) y *= static_cast<T>(alpha);
    if (c) {
      Shape ci = broadcastIndex(c->shape(), shape);
      T *yd = out.data<T>();
      for (int64_t i = 0; i < m * n; ++i) yd[i] += static_cast<T>(beta) * c->data<T>()[ci[i]];
    }
  });
  return {out};
}

// ---- sliding windows (Conv, pools) ----

// Where each window element of each output position reads, in one
// [N, C] plane of the input: for output position p (row-major over the
// output spatial dims) and kernel position k, entry p * K + k is the input
// offset in the plane, or kInPadding / kBeyondPadding for elements in the
// padding or past it (the latter only in ceil mode's overhanging windows).
constexpr int64_t kInPadding = -1, kBeyondPadding = -2;

struct Windows {
  Shape in;  // spatial dims of the input
  int64_t positions = 1, kernelSize = 1, plane = 1;
  std::vector<int64_t> table;
};

Windows windowsOf(const Op &op, const Tensor &x, const Shape &outShape, const Shape &kernel) {
  size_t n = x.rank() - 2;
  Windows w;
  w.in = Shape(x.shape().begin() + 2, x.shape().end());
  Shape out(outShape.begin() + 2, outShape.end()), pads;
  ops::windowOutputDims(op, std::vector<Dim>(w.in.begin(), w.in.end()), kernel, &pads);
  Shape strides = op.getInts("strides", Shape(n, 1)), dil = op.getInts("dilations", Shape(n, 1));
  Shape inStrides = stridesOf(w.in);
  w.positions = product(out, 0, n);
  w.kernelSize = product(kernel, 0, n);
  w.plane = product(w.in, 0, n);
  w.table.resize(w.positions * w.kernelSize);
  Shape o(n, 0), k(n, 0);
  for (int64_t p = 0; p < w.positions; ++p) {
    for (int64_t q = 0; q < w.kernelSize; ++q) {
      int64_t off = 0;
      bool padding = false, beyond = false;
      for (size_t j = 0; j < n; ++j) {
        int64_t at = o[j] * strides[j] - pads[j] + k[j] * dil[j];
        beyond |= at < -pads[j] || at >= w.in[j] + pads[j + n];
        padding |= at < 0 || at >= w.in[j];
        off += at * inStrides[j];
      }
      w.table[p * w.kernelSize + q] = beyond ? kBeyondPadding : padding ? kInPadding : off;
      for (size_t j = n; j-- > 0;) {  // next kernel position
        if (++k[j] < kernel[j]) break;
        k[j] = 0;
      }
    }
    for (size_t j = n; j-- > 0;) {  // next output position
      if (++o[j] < out[j]) break;
      o[j] = 0;
    }
  }
  return w;
}

Shape kernelShapeOf(const Op &op, const Tensor &weights) {
  if (op.hasAttr("kernel_shape")) return op.getInts("kernel_shape");
  return Shape(weights.shape().begin() + 2, weights.shape().end());
}

EvalResults convKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0], &w = *in[1];
  const Tensor *bias = in.size() > 2 ? in[2] : nullptr;
  Shape shape = resultShapes(op, in)[0];
  Windows win = windowsOf(op, x, shape, kernelShapeOf(op, w));
  int64_t batch = x.dim(0), channels = x.dim(1), m = w.dim(0), groups = op.getInt("group", 1);
  int64_t cg = channels / groups, mg = m / groups, rows = cg * win.kernelSize, cols = win.positions;
  Tensor out(x.dtype(), shape), b = bias ? as(*bias, x) : Tensor();
  dispatchFloat(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    RowMatrix<T> col(rows, cols);  // im2col: one row per (channel, kernel position)
    for (int64_t nb = 0; nb < batch; ++nb)
      for (int64_t g = 0; g < groups; ++g) {
        for (int64_t ch = 0; ch < cg; ++ch) {
          const T *plane = x.data<T>() + (nb * channels + g * cg + ch) * win.plane;
          for (int64_t q = 0; q < win.kernelSize; ++q)
            for (int64_t p = 0; p < cols; ++p) {
              int64_t off = win.table[p * win.kernelSize + q];
              col(ch * win.kernelSize + q, p) = off >= 0 ? plane[off] : T(0);
            }
        }
        auto y = matrix(out.data<T>() + (nb * m + g * mg) * cols, mg, cols);
        y.noalias() = matrix(w.data<T>() + g * mg * rows, mg, rows) * col;
        if (bias)
          for (int64_t i = 0; i < mg; ++i) y.row(i).array() += b.data<T>()[g * mg + i];
      }
  });
  return {out};
}

EvalResults poolKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  std::vector<Shape> shapes = resultShapes(op, in);
  Windows win = windowsOf(op, x, shapes[0], op.getInts("kernel_shape"));
  bool isMax = op.kind == "MaxPool", includePad = op.getInt("count_include_pad", 0) != 0;
  bool columnMajor = op.getInt("storage_order", 0) != 0;
  bool wantIndices = op.outputs.size() > 1;
  int64_t planes = x.dim(0) * x.dim(1);
  Tensor y(x.dtype(), shapes[0]), indices(DType::I64, shapes[0]);
  // Offset in the plane -> index in the plane in column-major order.
  auto columnMajorIndex = [&](int64_t off) {
    size_t n = win.in.size();
    Shape coord(n);
    for (size_t j = n; j-- > 0; off /= win.in[j]) coord[j] = off % win.in[j];
    int64_t idx = 0;
    for (size_t j = n; j-- > 0;) idx = idx * win.in[j] + coord[j];
    return idx;
  };
  dispatch(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    for (int64_t pl = 0; pl < planes; ++pl) {
      const T *src = x.data<T>() + pl * win.plane;
      for (int64_t p = 0; p < win.positions; ++p) {
        const int64_t *offs = &win.table[p * win.kernelSize];
        int64_t at = pl * win.positions + p;
        if (isMax) {
          int64_t best = -1;
          for (int64_t q = 0; q < win.kernelSize; ++q)
            if (offs[q] >= 0 && (best < 0 || src[offs[q]] > src[best])) best = offs[q];
          y.data<T>()[at] = best >= 0 ? src[best] : std::numeric_limits<T>::lowest();
          if (wantIndices)
            indices.data<int64_t>()[at] = pl * win.plane + (columnMajor ? columnMajorIndex(best) : best);
        } else {
          double sum = 0;
          int64_t count = 0;
          for (int64_t q = 0; q < win.kernelSize; ++q) {
            if (offs[q] >= 0) sum += src[offs[q]];
            count += offs[q] >= 0 || (includePad && offs[q] == kInPadding);
          }
          y.data<T>()[at] = static_cast<T>(sum / count);
        }
      }
    }
  });
  if (wantIndices) return {y, indices};
  return {y};
}

// GlobalAveragePool / GlobalMaxPool: one value per [N, C] plane.
EvalResults globalPoolKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  Tensor y(x.dtype(), resultShapes(op, in)[0]);
  int64_t plane = product(x.shape(), 2, x.rank());
  bool isMax = op.kind == "GlobalMaxPool";
  dispatchFloat(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    for (int64_t pl = 0; pl < y.numel(); ++pl) {
      const T *src = x.data<T>() + pl * plane;
      y.data<T>()[pl] =
          isMax ? *std::max_element(src, src + plane) : std::accumulate(src, src + plane, T(0)) / T(plane);
    }
  });
  return {y};
}

// ---- per-axis ops ----

// Softmax, LogSoftmax, Hardmax: each lane along the axis independently.
EvalResults axiswiseKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  int64_t axis = normAxis(op.getInt("axis", -1), x.rank(), op);
  int64_t outer = product(x.shape(), 0, axis), n = x.dim(axis),
          inner = product(x.shape(), axis + 1, x.rank());
  bool softmax = op.kind == "Softmax", hardmax = op.kind == "Hardmax";  // else LogSoftmax
  Tensor y(x.dtype(), x.shape());
  dispatchFloat(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    for (int64_t o = 0; o < outer; ++o)
      for (int64_t i = 0; i < inner; ++i) {
        const T *src = x.data<T>() + o * n * inner + i;
        T *dst = y.data<T>() + o * n * inner + i;
        int64_t argmax = 0;
        for (int64_t j = 1; j < n; ++j)
          if (src[j * inner] > src[argmax * inner]) argmax = j;
        if (hardmax) {
          for (int64_t j = 0; j < n; ++j) dst[j * inner] = j == argmax;
          continue;
        }
        T max = src[argmax * inner], sum = 0;  // shifted by the max against overflow
        for (int64_t j = 0; j < n; ++j) {
          dst[j * inner] = std::exp(src[j * inner] - max);
          sum += dst[j * inner];
        }
        T logSum = std::log(sum);
        for (int64_t j = 0; j < n; ++j)
          dst[j * inner] = softmax ? dst[j * inner] / sum : src[j * inner] - max - logSum;
      }
  });
  return {y};
}

// ---- normalizations ----

// Mean and population variance of `blocks` runs of `len` contiguous
// elements, `step` elements apart.
template <typename T>
std::pair<T, T> moments(const T *x, int64_t blocks, int64_t len, int64_t step) {
  T sum = 0, sq = 0, count = static_cast<T>(blocks * len);
  for (int64_t b = 0; b < blocks; ++b)
    for (int64_t i = 0; i < len; ++i) sum += x[b * step + i];
  T mean = sum / count;
  for (int64_t b = 0; b < blocks; ++b)
    for (int64_t i = 0; i < len; ++i) {
      T d = x[b * step + i] - mean;
      sq += d * d;
    }
  return {mean, sq / count};
}

EvalResults layerNormKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  std::vector<Shape> shapes = resultShapes(op, in);
  int64_t axis = normAxis(op.getInt("axis", -1), x.rank(), op);
  double eps = op.getFloat("epsilon", 1e-5);
  Shape lane(x.shape().begin() + axis, x.shape().end());
  int64_t outer = product(x.shape(), 0, axis), n = product(lane, 0, lane.size());
  Shape si = broadcastIndex(in[1]->shape(), lane);
  Shape bi = in.size() > 2 && in[2] ? broadcastIndex(in[2]->shape(), lane) : Shape();
  Tensor y(x.dtype(), x.shape()), mean(x.dtype(), shapes.size() > 1 ? shapes[1] : Shape{outer});
  Tensor invStd(x.dtype(), mean.shape());
  dispatchFloat(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    const T *scale = in[1]->data<T>(), *bias = bi.empty() ? nullptr : in[2]->data<T>();
    for (int64_t o = 0; o < outer; ++o) {
      const T *src = x.data<T>() + o * n;
      T *dst = y.data<T>() + o * n;
      auto [mu, var] = moments(src, 1, n, 0);
      T inv = T(1) / std::sqrt(var + static_cast<T>(eps));
      for (int64_t i = 0; i < n; ++i)
        dst[i] = (src[i] - mu) * inv * scale[si[i]] + (bias ? bias[bi[i]] : T(0));
      mean.data<T>()[o] = mu;
      invStd.data<T>()[o] = inv;
    }
  });
  EvalResults out = {y, mean.castTo(DType::F32), invStd.castTo(DType::F32)};
  out.resize(op.outputs.size());
  return out;
}

EvalResults batchNormKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  resultShapes(op, in);  // checks
  Tensor scale = as(*in[1], x), bias = as(*in[2], x), mean = as(*in[3], x), var = as(*in[4], x);
  double eps = op.getFloat("epsilon", 1e-5), momentum = op.getFloat("momentum", 0.9);
  bool training = op.getInt("training_mode", 0) != 0;
  int64_t batch = x.dim(0), channels = x.dim(1), plane = product(x.shape(), 2, x.rank());
  Tensor y(x.dtype(), x.shape()), runMean(x.dtype(), {channels}), runVar(x.dtype(), {channels});
  dispatchFloat(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    for (int64_t ch = 0; ch < channels; ++ch) {
      T mu = mean.data<T>()[ch], sigma2 = var.data<T>()[ch];
      if (training) {  // normalize by the batch's statistics, update the running ones
        std::tie(mu, sigma2) = moments(x.data<T>() + ch * plane, batch, plane, channels * plane);
        T mom = static_cast<T>(momentum);
        runMean.data<T>()[ch] = mean.data<T>()[ch] * mom + mu * (T(1) - mom);
        runVar.data<T>()[ch] = var.data<T>()[ch] * mom + sigma2 * (T(1) - mom);
      }
      T inv = T(1) / std::sqrt(sigma2 + static_cast<T>(eps)), s = scale.data<T>()[ch], b = bias.data<T>()[ch];
      for (int64_t nb = 0; nb < batch; ++nb) {
        int64_t base = (nb * channels + ch) * plane;
        for (int64_t i = 0; i < plane; ++i)
          y.data<T>()[base + i] = (x.data<T>()[base + i] - mu) * inv * s + b;
      }
    }
  });
  EvalResults out = {y, runMean.castTo(in[3]->dtype()), runVar.castTo(in[4]->dtype())};
  out.resize(op.outputs.size());
  return out;
}

EvalResults instanceNormKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  resultShapes(op, in);  // checks
  double eps = op.getFloat("epsilon", 1e-5);
  int64_t channels = x.dim(1), plane = product(x.shape(), 2, x.rank());
  Tensor y(x.dtype(), x.shape());
  dispatchFloat(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    for (int64_t pl = 0; pl < x.dim(0) * channels; ++pl) {
      const T *src = x.data<T>() + pl * plane;
      T *dst = y.data<T>() + pl * plane;
      auto [mu, var] = moments(src, 1, plane, 0);
      T inv = T(1) / std::sqrt(var + static_cast<T>(eps));
      T s = in[1]->data<T>()[pl % channels], b = in[2]->data<T>()[pl % channels];
      for (int64_t i = 0; i < plane; ++i) dst[i] = (src[i] - mu) * inv * s + b;
    }
  });
  return {y};
}

EvalResults meanVarianceNormKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  resultShapes(op, in);  // checks
  // Each element's group: its index in x's shape with the reduced axes set to 1.
  Shape groupShape = x.shape();
  for (int64_t a : op.getInts("axes", {0, 2, 3})) groupShape[normAxis(a, x.rank(), op)] = 1;
  Shape group = broadcastIndex(groupShape, x.shape());
  int64_t groups = checkedNumel(groupShape), perGroup = x.numel() / std::max<int64_t>(groups, 1);
  Tensor y(x.dtype(), x.shape());
  dispatchFloat(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    const T *src = x.data<T>();
    std::vector<T> mean(groups, 0), meanSq(groups, 0);
    for (int64_t i = 0; i < x.numel(); ++i) {
      mean[group[i]] += src[i] / T(perGroup);
      meanSq[group[i]] += src[i] * src[i] / T(perGroup);
    }
    // ONNX's definition: (X - E[X]) / (sqrt(E[X^2] - E[X]^2) + 1e-9).
    for (int64_t i = 0; i < x.numel(); ++i) {
      int64_t g = group[i];
      y.data<T>()[i] = (src[i] - mean[g]) / (std::sqrt(meanSq[g] - mean[g] * mean[g]) + T(1e-9));
    }
  });
  return {y};
}

// ---- Einsum ----

// Sums, over every combination of the label values, the product of the
// operands' elements into the output element. Each label has one stride per
// operand (the sum of its dims' strides, so that a repeated label walks a
// diagonal; 0 where the operand broadcasts) and one in the output (0 for
// summed labels).
EvalResults einsumKernel(const Op &op, const Args &in) {
  Shape outShape = resultShapes(op, in)[0];
  std::vector<size_t> ranks;
  for (const Tensor *t : in) ranks.push_back(t->rank());
  std::vector<std::vector<int>> terms = ops::parseEinsum(op, ranks);
  const std::vector<int> &outTerm = terms.back();

  std::vector<int> labels(outTerm);  // output labels first, then the summed ones
  std::map<int, int64_t> size;
  for (size_t k = 0; k < in.size(); ++k)
    for (size_t j = 0; j < terms[k].size(); ++j) {
      int l = terms[k][j];
      if (std::find(labels.begin(), labels.end(), l) == labels.end()) labels.push_back(l);
      size[l] = std::max(size[l], in[k]->dim(j));
    }
  size_t nl = labels.size();
  Shape sizes(nl), outStrides(nl, 0), outDimStrides = stridesOf(outShape);
  for (size_t l = 0; l < nl; ++l) {
    sizes[l] = l < outTerm.size() ? outShape[l] : size[labels[l]];
    if (l < outTerm.size()) outStrides[l] = outDimStrides[l];
  }
  std::vector<Shape> strides(in.size(), Shape(nl, 0));
  for (size_t k = 0; k < in.size(); ++k) {
    Shape dimStrides = stridesOf(in[k]->shape());
    for (size_t j = 0; j < terms[k].size(); ++j) {
      size_t l = std::find(labels.begin(), labels.end(), terms[k][j]) - labels.begin();
      if (in[k]->dim(j) != 1) strides[k][l] += dimStrides[j];
    }
  }

  Tensor out(in[0]->dtype(), outShape);
  int64_t total = checkedNumel(sizes);
  dispatchNumeric(out.dtype(), [&](auto tag) {
    using T = decltype(tag);
    std::vector<const T *> src;
    for (const Tensor *t : in) src.push_back(t->data<T>());
    T *dst = out.data<T>();
    Shape idx(nl, 0), off(in.size(), 0);
    int64_t outOff = 0;
    for (int64_t it = 0; it < total; ++it) {
      T p = 1;
      for (size_t k = 0; k < src.size(); ++k) p *= src[k][off[k]];
      dst[outOff] += p;
      for (size_t l = nl; l-- > 0;) {  // odometer over the label values
        for (size_t k = 0; k < src.size(); ++k) off[k] += strides[k][l];
        outOff += outStrides[l];
        if (++idx[l] < sizes[l]) break;
        for (size_t k = 0; k < src.size(); ++k) off[k] -= strides[k][l] * sizes[l];
        outOff -= outStrides[l] * sizes[l];
        idx[l] = 0;
      }
    }
  });
  return {out};
}

}  // namespace
}  // namespace eval

void registerNnKernels(EvalKernelRegistry &r) {
  using namespace eval;
  r.add("MatMul", matMulKernel);
  r.add("Gemm", gemmKernel);
  r.add("Conv", convKernel);
  r.add("AveragePool", poolKernel);
  r.add("MaxPool", poolKernel);
  r.add("GlobalAveragePool", globalPoolKernel);
  r.add("GlobalMaxPool", globalPoolKernel);
  for (const char *op : {"Softmax", "LogSoftmax", "Hardmax"}) r.add(op, axiswiseKernel);
  r.add("LayerNormalization", layerNormKernel);
  r.add("BatchNormalization", batchNormKernel);
  r.add("InstanceNormalization", instanceNormKernel);
  r.add("MeanVarianceNormalization", meanVarianceNormKernel);
  r.add("Einsum", einsumKernel);
}

}  // namespace etac
