// Evaluator kernels of etac's fused ops (ir/lib/ops/Etac.cpp), computed
// directly from their definitions; the matrix products go through Eigen.
#include <Eigen/Core>
#include <cmath>

#include "KernelUtil.h"

namespace etac {

namespace eval {

namespace {

template <typename F>
decltype(auto) dispatchFloat(DType dt, F &&f) {
  if (dt == DType::F32) return f(float{});
  if (dt == DType::F64) return f(double{});
  fail("element type ", dtypeName(dt), " is not supported (expected f32 or f64)");
}

template <typename T>
using RowMatrix = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <typename T>
using ConstMap = Eigen::Map<const RowMatrix<T>>;

// x [..., K] @ w [K, N] (+ b [N]) as a row-major [rows, N] matrix.
template <typename T>
RowMatrix<T> linear(const T *x, int64_t rows, const Tensor &w, const Tensor *b) {
  RowMatrix<T> y = ConstMap<T>(x, rows, w.dim(0)) * ConstMap<T>(w.data<T>(), w.dim(0), w.dim(1));
  if (b) y.rowwise() += Eigen::Map<const Eigen::Matrix<T, 1, Eigen::Dynamic>>(b->data<T>(), w.dim(1));
  return y;
}

Kernels linearKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0], &w = *in[1];
  const Tensor *b = in.size() > 2 ? in[2] : nullptr;
  Tensor out(x.dtype(), resultShapes(op, in)[0]);
  dispatchFloat(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    int64_t rows = product(x.shape(), 0, x.rank() - 1);
    Eigen::Map<RowMatrix<T>>(out.data<T>(), rows, w.dim(1)) = linear(x.data<T>(), rows, w, b);
  });
  return {out};
}

Kernels rmsNormKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0], &w = *in[1];
  double eps = op.getFloat("epsilon", 0.0);
  resultShapes(op, in);  // checks the operands
  Tensor y(x.dtype(), x.shape());
  dispatchFloat(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    int64_t n = x.shape().back(), rows = n ? x.numel() / n : 0;
    for (int64_t r = 0; r < rows; ++r) {
      const T *src = x.data<T>() + r * n;
      T *dst = y.data<T>() + r * n;
      T sq = 0;
      for (int64_t i = 0; i < n; ++i) sq += src[i] * src[i];
      T inv = T(1) / std::sqrt(sq / static_cast<T>(n) + static_cast<T>(eps));
      for (int64_t i = 0; i < n; ++i) dst[i] = src[i] * inv * w.data<T>()[i];
    }
  });
  return {y};
}

template <typename T>
T gelu(T x, bool tanhForm) {
  if (tanhForm) {
    const T k = static_cast<T>(0.7978845608028654);  // sqrt(2/pi)
    return T(0.5) * x * (T(1) + std::tanh(k * (x + T(0.044715) * x * x * x)));
  }
  return T(0.5) * x * (T(1) + std::erf(x * static_cast<T>(0.7071067811865476)));
}

template <typename T>
T silu(T x) {
  return x / (T(1) + std::exp(-x));
}

Kernels geluKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  resultShapes(op, in);
  bool tanhForm = op.getString("approximate", "none") == "tanh";
  Tensor y(x.dtype(), x.shape());
  dispatchFloat(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    for (int64_t i = 0; i < x.numel(); ++i) y.data<T>()[i] = gelu(x.data<T>()[i], tanhForm);
  });
  return {y};
}

Kernels siluKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  resultShapes(op, in);
  Tensor y(x.dtype(), x.shape());
  dispatchFloat(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    for (int64_t i = 0; i < x.numel(); ++i) y.data<T>()[i] = silu(x.data<T>()[i]);
  });
  return {y};
}

Kernels swiGluKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0], &wg = *in[1], &wu = *in[2], &wd = *in[3];
  Tensor out(x.dtype(), resultShapes(op, in)[0]);
  dispatchFloat(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    int64_t rows = product(x.shape(), 0, x.rank() - 1);
    RowMatrix<T> gate = linear(x.data<T>(), rows, wg, nullptr);
    RowMatrix<T> up = linear(x.data<T>(), rows, wu, nullptr);
    RowMatrix<T> h = gate.unaryExpr([](T v) { return silu(v); }).cwiseProduct(up);
    Eigen::Map<RowMatrix<T>>(out.data<T>(), rows, wd.dim(1)) = linear(h.data(), rows, wd, nullptr);
  });
  return {out};
}

}  // namespace

}  // namespace eval

void registerEtacKernels(KernelRegistry &r) {
  using namespace eval;
  r.add("Linear", linearKernel);
  r.add("RMSNorm", rmsNormKernel);
  r.add("GELU", geluKernel);
  r.add("SiLU", siluKernel);
  r.add("SwiGLU", swiGluKernel);
}

}  // namespace etac
