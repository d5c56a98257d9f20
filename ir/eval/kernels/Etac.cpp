// Evaluator kernels of etac's fused ops (ir/lib/ops/Etac.cpp), computed
// directly from their definitions; the matrix products go through Eigen.
#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>

#include "EvalUtil.h"
#include "etac/ir/PackedQkv.h"

namespace etac {

namespace eval {

namespace {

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

EvalResults rmsNormKernel(const Op &op, const Args &in) {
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

// y = GELU {approximate} or SiLU {alpha} of x elementwise, the attributes
// read from `op`: the GELU and SiLU ops, and a Linear's epilogue
// (fuse-epilogue). y may be x.
void activate(const std::string &kind, const Op &op, const Tensor &x, Tensor &y) {
  bool tanhForm = op.getString("approximate", "none") == "tanh";
  double alpha = op.getFloat("alpha", 1.0);
  dispatchFloat(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    const T *src = x.data<T>();
    T *dst = y.data<T>();
    for (int64_t i = 0; i < x.numel(); ++i) {
      T v = src[i];
      dst[i] = kind == "GELU" ? gelu(v, tanhForm)
               : alpha == 1.0 ? silu(v)
                              : T(v / (T(1) + std::exp(-T(alpha) * v)));
    }
  });
}

EvalResults geluKernel(const Op &op, const Args &in) {
  resultShapes(op, in);
  Tensor y(in[0]->dtype(), in[0]->shape());
  activate("GELU", op, *in[0], y);
  return {y};
}

EvalResults siluKernel(const Op &op, const Args &in) {
  resultShapes(op, in);
  Tensor y(in[0]->dtype(), in[0]->shape());
  activate("SiLU", op, *in[0], y);
  return {y};
}

// A fused product's residual operand (fuse-epilogue), of the result's type.
void addResidual(const Tensor *r, Tensor &out) {
  if (!r) return;
  dispatchFloat(out.dtype(), [&](auto tag) {
    using T = decltype(tag);
    Eigen::Map<Eigen::Array<T, Eigen::Dynamic, 1>>(out.data<T>(), out.numel()) +=
        Eigen::Map<const Eigen::Array<T, Eigen::Dynamic, 1>>(r->data<T>(), r->numel());
  });
}

EvalResults linearKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0], &w = *in[1];
  const Tensor *b = in.size() > 2 ? in[2] : nullptr;
  Tensor out(x.dtype(), resultShapes(op, in)[0]);
  dispatchFloat(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    int64_t rows = product(x.shape(), 0, x.rank() - 1);
    Eigen::Map<RowMatrix<T>>(out.data<T>(), rows, w.dim(1)) = linear(x.data<T>(), rows, w, b);
  });
  // The epilogue (fuse-epilogue), as the GELU or SiLU op computes it, then
  // the residual as the Add did.
  if (std::string a = op.getString("activation", ""); !a.empty()) activate(a, op, out, out);
  addResidual(in.size() > 3 ? in[3] : nullptr, out);
  return {out};
}

EvalResults swiGluKernel(const Op &op, const Args &in) {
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
  addResidual(in.size() > 4 ? in[4] : nullptr, out);
  return {out};
}

// cos and sin of the RoPE angles [L, d]: f = float(pos) * inv_freq in f32,
// per element the angle of its pair: i for (i, i + d/2) (rotate-half) or for
// (2i, 2i+1) (interleaved), as the export computes them (Cast, Mul, Cos,
// Sin), so the fused op matches the unfused graph bit for bit.
struct RopeTables {
  std::vector<float> cos, sin;
  int64_t d = 0;
  bool interleaved = false;
};

RopeTables ropeTables(const Tensor &pos, const Tensor &invFreq, int64_t d, bool interleaved) {
  RopeTables t;
  t.d = d;
  t.interleaved = interleaved;
  int64_t len = pos.numel(), half = d / 2;
  t.cos.resize(len * d);
  t.sin.resize(len * d);
  for (int64_t l = 0; l < len; ++l)
    for (int64_t e = 0; e < d; ++e) {
      int64_t i = interleaved ? e / 2 : e % half;
      float f = static_cast<float>(pos.data<int64_t>()[l]) * static_cast<float>(invFreq.getDouble(i));
      t.cos[l * d + e] = std::cos(f);
      t.sin[l * d + e] = std::sin(f);
    }
  return t;
}

// dst[0, d) = RoPE of src[0, d) (strided by `stride`) at sequence position l:
// x*cos + rot(x)*sin, rot(x) = (-x2, x1) per pair (x1, x2).
template <typename T>
void rotate(const T *src, int64_t stride, T *dst, int64_t l, const RopeTables &t) {
  int64_t d = t.d, half = d / 2;
  for (int64_t i = 0; i < d; ++i) {
    T rot;
    if (t.interleaved)
      rot = i % 2 == 0 ? -src[(i + 1) * stride] : src[(i - 1) * stride];
    else
      rot = i < half ? -src[(i + half) * stride] : src[(i - half) * stride];
    dst[i] = src[i * stride] * static_cast<T>(t.cos[l * d + i]) + rot * static_cast<T>(t.sin[l * d + i]);
  }
}

EvalResults rotaryEmbeddingKernel(const Op &op, const Args &in) {
  const Tensor &x = *in[0];
  resultShapes(op, in);
  int64_t d = x.shape().back(), len = x.dim(x.rank() - 2);
  RopeTables t = ropeTables(*in[1], *in[2], d, op.getInt("interleaved", 0) != 0);
  Tensor y(x.dtype(), x.shape());
  dispatchFloat(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    for (int64_t r = 0; r < x.numel() / std::max<int64_t>(d, 1); ++r)
      rotate(x.data<T>() + r * d, 1, y.data<T>() + r * d, r % len, t);
  });
  return {y};
}

// Columns [offset, offset + width) of x's last axis.
Tensor lastAxisColumns(const Tensor &x, int64_t offset, int64_t width) {
  std::vector<int64_t> shape = x.shape();
  int64_t n = shape.back(), rows = x.numel() / n;
  shape.back() = width;
  Tensor r(x.dtype(), shape);
  size_t es = dtypeSize(x.dtype());
  const char *src = static_cast<const char *>(x.raw());
  char *dst = static_cast<char *>(r.raw());
  for (int64_t i = 0; i < rows; ++i)
    std::memcpy(dst + i * width * es, src + (i * n + offset) * es, width * es);
  return r;
}

// Per batch and (query) head: softmax_j(scale q_i . k_j + mask) v_j, q and k rotated
// first when positions are given; a causal op never looks at keys j > i.
EvalResults attentionKernel(const Op &op, const Args &in) {
  // The type function checks the operands first (packed: the widths add up).
  std::vector<std::vector<int64_t>> outShape = resultShapes(op, in);
  // Packed q, k, v (pack-qkv): the column blocks of operand 0, copied apart.
  std::optional<PackedQkv> packed = packedQkv(op);
  std::array<Tensor, 3> parts;
  if (packed)
    for (int i = 0; i < 3; ++i) parts[i] = lastAxisColumns(*in[0], packed->offset[i], packed->width[i]);
  const Tensor &q = packed ? parts[0] : *in[0], &k = packed ? parts[1] : *in[1],
               &v = packed ? parts[2] : *in[2];
  const Tensor *mask = in.size() > 3 ? in[3] : nullptr;
  bool rope = in.size() > 4 && in[4];
  Tensor out(q.dtype(), outShape[0]);
  int64_t heads = op.getInt("heads"), causal = op.getInt("causal", 0);
  double scale = op.getFloat("scale", 1.0);
  // Grouped-query attention: query head h reads k/v head h / group.
  int64_t kvHeads = op.getInt("kv_heads", heads), group = heads / kvHeads;
  int64_t batch = q.dim(0), lq = q.dim(1), lk = k.dim(1), dk = q.dim(2) / heads, dv = v.dim(2) / kvHeads;
  std::vector<int64_t> maskIndex;
  if (mask) maskIndex = broadcastIndex(mask->shape(), {batch, heads, lq, lk});
  RopeTables t;
  if (rope) t = ropeTables(*in[4], *in[5], dk, op.getInt("interleaved", 0) != 0);
  dispatchFloat(q.dtype(), [&](auto tag) {
    using T = decltype(tag);
    std::vector<T> qh(lq * dk), kh(lk * dk), s(lk);
    for (int64_t b = 0; b < batch; ++b)
      for (int64_t h = 0; h < heads; ++h) {
        // This head's q and k rows, contiguous (and rotated).
        const T *qb = q.data<T>() + b * lq * q.dim(2) + h * dk,
                *kb = k.data<T>() + b * lk * k.dim(2) + h / group * dk;
        for (int64_t i = 0; i < lq; ++i)
          for (int64_t e = 0; e < dk; ++e) qh[i * dk + e] = qb[i * q.dim(2) + e];
        for (int64_t j = 0; j < lk; ++j)
          for (int64_t e = 0; e < dk; ++e) kh[j * dk + e] = kb[j * k.dim(2) + e];
        if (rope) {
          std::vector<T> tmp(dk);
          for (int64_t i = 0; i < lq; ++i) {
            rotate(&qh[i * dk], 1, tmp.data(), i, t);
            std::copy(tmp.begin(), tmp.end(), &qh[i * dk]);
          }
          for (int64_t j = 0; j < lk; ++j) {
            rotate(&kh[j * dk], 1, tmp.data(), j, t);
            std::copy(tmp.begin(), tmp.end(), &kh[j * dk]);
          }
        }
        for (int64_t i = 0; i < lq; ++i) {
          int64_t n = causal ? i + 1 : lk;
          T max = -std::numeric_limits<T>::infinity();
          for (int64_t j = 0; j < n; ++j) {
            T dot = 0;
            for (int64_t e = 0; e < dk; ++e) dot += qh[i * dk + e] * kh[j * dk + e];
            s[j] = dot * static_cast<T>(scale);
            if (mask) s[j] += mask->data<T>()[maskIndex[((b * heads + h) * lq + i) * lk + j]];
            max = std::max(max, s[j]);
          }
          T sum = 0;
          for (int64_t j = 0; j < n; ++j) {
            // A row masked everywhere gives NaN, as the unfused softmax does.
            s[j] = std::exp(s[j] - max);
            sum += s[j];
          }
          T *dst = out.data<T>() + (b * lq + i) * out.dim(2) + h * dv;
          for (int64_t e = 0; e < dv; ++e) dst[e] = 0;
          for (int64_t j = 0; j < n; ++j) {
            const T *vr = v.data<T>() + (b * lk + j) * v.dim(2) + h / group * dv;
            for (int64_t e = 0; e < dv; ++e) dst[e] += s[j] / sum * vr[e];
          }
        }
      }
  });
  return {out};
}

EvalResults positionsKernel(const Op &op, const Args &in) {
  Tensor out(DType::I64, resultShapes(op, in)[0]);
  for (int64_t i = 0; i < out.numel(); ++i) out.data<int64_t>()[i] = i;
  return {out};
}

}  // namespace

}  // namespace eval

void registerEtacKernels(EvalKernelRegistry &r) {
  using namespace eval;
  r.add("Linear", linearKernel);
  r.add("RMSNorm", rmsNormKernel);
  r.add("GELU", geluKernel);
  r.add("SiLU", siluKernel);
  r.add("SwiGLU", swiGluKernel);
  r.add("RotaryEmbedding", rotaryEmbeddingKernel);
  r.add("Attention", attentionKernel);
  r.add("Positions", positionsKernel);
}

}  // namespace etac
