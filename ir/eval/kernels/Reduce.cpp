// Reference kernels of the Reduce family. A reduction splits the input's
// dims into kept and reduced ones; offsetsOver() lists the flat offsets of
// each sub-grid, so output element o reduces x[bases[o] + offsets[i]] over i.
#include <cmath>
#include <limits>
#include <type_traits>
#include <vector>

#include "EvalUtil.h"

namespace etac {
namespace {

// Flat offsets (row-major over the selected dims, the others fixed at 0) of
// every element of the sub-grid of `shape` spanned by the dims in `select`.
std::vector<int64_t> offsetsOver(const std::vector<int64_t> &shape, const std::vector<bool> &select) {
  std::vector<int64_t> strides = eval::stridesOf(shape), offs = {0};
  for (size_t d = 0; d < shape.size(); ++d) {
    if (!select[d]) continue;
    std::vector<int64_t> next;
    next.reserve(offs.size() * shape[d]);
    for (int64_t base : offs)
      for (int64_t i = 0; i < shape[d]; ++i) next.push_back(base + i * strides[d]);
    offs = std::move(next);
  }
  return offs;
}

std::vector<bool> inverted(std::vector<bool> v) {
  v.flip();
  return v;
}

// The output shape of reducing the dims in `reduced`.
std::vector<int64_t> reducedShape(const std::vector<int64_t> &shape, const std::vector<bool> &reduced,
                                  bool keepdims) {
  std::vector<int64_t> out;
  for (size_t d = 0; d < shape.size(); ++d) {
    if (!reduced[d])
      out.push_back(shape[d]);
    else if (keepdims)
      out.push_back(1);
  }
  return out;
}

// ---- accumulation ----

// Sums and products accumulate floats in their own type and integers in
// uint64_t: its arithmetic wraps (defined behaviour) and is exact modulo 2^64
// for signed values too, so narrowing the result gives wrapping semantics.
template <typename T>
using Acc = std::conditional_t<std::is_floating_point_v<T>, T, uint64_t>;

// An accumulated value as a number: signed integers read back as int64_t.
template <typename T>
auto accValue(Acc<T> a) {
  if constexpr (std::is_integral_v<T> && std::is_signed_v<T>)
    return static_cast<int64_t>(a);
  else
    return a;
}

template <typename T>
Acc<T> absAcc(T x) {
  if constexpr (std::is_floating_point_v<T>)
    return std::abs(x);
  else if constexpr (std::is_signed_v<T>)
    return x < 0 ? Acc<T>(0) - Acc<T>(x) : Acc<T>(x);
  else
    return x;
}

// f(s) for a real-valued f (sqrt, log) of an accumulated s: in T for floats,
// in double for integers with the result truncated.
template <typename T, typename F>
T realOf(Acc<T> s, F f) {
  if constexpr (std::is_floating_point_v<T>)
    return f(s);
  else
    return saturatingCast<T>(f(static_cast<double>(accValue<T>(s))));
}

// One reduced group: the elements x[base + offs[i]].
template <typename T>
struct Group {
  const T *base;
  const std::vector<int64_t> &offs;
  int64_t size() const { return static_cast<int64_t>(offs.size()); }
  T operator[](int64_t i) const { return base[offs[i]]; }
};

template <typename T, typename F>
Acc<T> sumOf(const Group<T> &g, F term) {
  Acc<T> s = 0;
  for (int64_t i = 0; i < g.size(); ++i) s += term(g[i]);
  return s;
}

template <typename T>
Acc<T> sum(const Group<T> &g) {
  return sumOf(g, [](T x) { return Acc<T>(x); });
}

template <typename T>
Acc<T> sumSquares(const Group<T> &g) {
  return sumOf(g, [](T x) { return Acc<T>(x) * Acc<T>(x); });
}

template <typename T>
Acc<T> l1(const Group<T> &g) {
  return sumOf(g, [](T x) { return absAcc(x); });
}

template <typename T>
T l2(const Group<T> &g) {
  return realOf<T>(sumSquares(g), [](auto s) { return std::sqrt(s); });
}

template <typename T>
T logSum(const Group<T> &g) {
  return realOf<T>(sum(g), [](auto s) { return std::log(s); });
}

template <typename T>
Acc<T> product(const Group<T> &g) {
  Acc<T> p = 1;
  for (int64_t i = 0; i < g.size(); ++i) p *= Acc<T>(g[i]);
  return p;
}

template <typename T>
T mean(const Group<T> &g) {
  if constexpr (std::is_floating_point_v<T>) {
    return sum(g) / static_cast<T>(g.size());
  } else {
    check(g.size() > 0, "integer mean of an empty set");
    auto n = static_cast<decltype(accValue<T>(0))>(g.size());
    return static_cast<T>(accValue<T>(sum(g)) / n);
  }
}

// Max/min of a group, NaN if it holds one; the empty group gives the
// identity (-inf / +inf, or the integer limits).
template <bool Max, typename T>
T extremum(const Group<T> &g) {
  using L = std::numeric_limits<T>;
  T best =
      Max ? (L::has_infinity ? -L::infinity() : L::lowest()) : (L::has_infinity ? L::infinity() : L::max());
  for (int64_t i = 0; i < g.size(); ++i) {
    T x = g[i];
    if constexpr (std::is_floating_point_v<T>)
      if (std::isnan(x)) return x;
    if (Max ? x > best : x < best) best = x;
  }
  return best;
}

// log(sum(e^x)) computed as m + log(sum(e^(x-m))), m the maximum, so that
// large x do not overflow; integers are computed in double.
template <typename T>
T logSumExp(const Group<T> &g) {
  using R = std::conditional_t<std::is_floating_point_v<T>, T, double>;
  R m = extremum<true>(g);
  if (!std::isfinite(m)) return static_cast<T>(m);  // NaN, +inf, or -inf (all -inf or empty)
  R s = 0;
  for (int64_t i = 0; i < g.size(); ++i) s += std::exp(R(g[i]) - m);
  R r = m + std::log(s);
  if constexpr (std::is_floating_point_v<T>)
    return r;
  else
    return saturatingCast<T>(r);
}

// ---- drivers ----

// Which dims `axes` reduces (empty: all), validated against `rank`.
std::vector<bool> reducedDims(const std::vector<int64_t> &axes, size_t rank, const Op &op) {
  std::vector<bool> reduced(rank, axes.empty());
  for (int64_t a : axes) {
    int64_t d = eval::normAxis(a, static_cast<int64_t>(rank), op);
    check(!reduced[d], "axis ", a, " is repeated");
    reduced[d] = true;
  }
  return reduced;
}

// A Reduce* kernel: reduceGroup(Group<T>) gives one output element (converted
// to T).
// Axes come from the `axes` attribute or, for ReduceSum, the second operand.
template <typename F>
EvalKernel reduction(F reduceGroup, bool axesOperand) {
  return
      [reduceGroup, axesOperand](const Op &op, const std::vector<const Tensor *> &in) -> std::vector<Tensor> {
        const Tensor &x = *in[0];
        std::vector<int64_t> axes;
        if (!axesOperand)
          axes = op.getInts("axes", {});
        else if (in.size() > 1 && in[1])
          axes = in[1]->toInts();
        if (axes.empty() && op.getInt("noop_with_empty_axes", 0) != 0) return {x};

        std::vector<bool> reduced = reducedDims(axes, x.rank(), op);
        std::vector<int64_t> bases = offsetsOver(x.shape(), inverted(reduced));
        std::vector<int64_t> offs = offsetsOver(x.shape(), reduced);
        Tensor out(x.dtype(), reducedShape(x.shape(), reduced, op.getInt("keepdims", 1) != 0));
        dispatch(x.dtype(), [&](auto tag) {
          using T = decltype(tag);
          if constexpr (std::is_same_v<T, bool>) {
            fail("bool operands are not supported");
          } else {
            const T *src = x.data<T>();
            T *dst = out.data<T>();
            for (size_t o = 0; o < bases.size(); ++o)
              dst[o] = static_cast<T>(reduceGroup(Group<T>{src + bases[o], offs}));
          }
        });
        return {out};
      };
}

// Walks each line of `x` along `axis`: f(T-typed data, base offset, stride,
// length) per line, the lines in row-major order of the other dims.
template <typename F>
void forEachLine(const Tensor &x, int64_t axis, F f) {
  std::vector<bool> alongAxis(x.rank(), false);
  alongAxis[axis] = true;
  std::vector<int64_t> bases = offsetsOver(x.shape(), inverted(alongAxis));
  int64_t stride = eval::stridesOf(x.shape())[axis], len = x.dim(axis);
  for (size_t l = 0; l < bases.size(); ++l) f(l, bases[l], stride, len);
}

EvalKernel argReduction(bool max) {
  return [max](const Op &op, const std::vector<const Tensor *> &in) -> std::vector<Tensor> {
    const Tensor &x = *in[0];
    int64_t axis = eval::normAxis(op.getInt("axis", 0), static_cast<int64_t>(x.rank()), op);
    bool last = op.getInt("select_last_index", 0) != 0;
    check(x.dim(axis) > 0, "cannot take the arg-extremum of an empty axis");
    std::vector<bool> reduced(x.rank(), false);
    reduced[axis] = true;
    Tensor out(DType::I64, reducedShape(x.shape(), reduced, op.getInt("keepdims", 1) != 0));
    int64_t *dst = out.data<int64_t>();
    dispatch(x.dtype(), [&](auto tag) {
      using T = decltype(tag);
      const T *src = x.data<T>();
      forEachLine(x, axis, [&](size_t l, int64_t base, int64_t stride, int64_t len) {
        int64_t best = 0;
        for (int64_t i = 1; i < len; ++i) {
          T v = src[base + i * stride], b = src[base + best * stride];
          bool better = max ? v > b : v < b;
          if (better || (last && v == b)) best = i;
        }
        dst[l] = best;
      });
    });
    return {out};
  };
}

Tensor cumSum(const Op &op, const Tensor &x, int64_t axisArg) {
  int64_t axis = eval::normAxis(axisArg, static_cast<int64_t>(x.rank()), op);
  bool exclusive = op.getInt("exclusive", 0) != 0, reverse = op.getInt("reverse", 0) != 0;
  Tensor out(x.dtype(), x.shape());
  dispatch(x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    if constexpr (std::is_same_v<T, bool>) {
      fail("bool operands are not supported");
    } else {
      const T *src = x.data<T>();
      T *dst = out.data<T>();
      forEachLine(x, axis, [&](size_t, int64_t base, int64_t stride, int64_t len) {
        Acc<T> running = 0;
        for (int64_t k = 0; k < len; ++k) {
          int64_t at = base + (reverse ? len - 1 - k : k) * stride;
          if (exclusive) dst[at] = static_cast<T>(running);
          running += Acc<T>(src[at]);
          if (!exclusive) dst[at] = static_cast<T>(running);
        }
      });
    }
  });
  return out;
}

}  // namespace

void registerReduceKernels(EvalKernelRegistry &r) {
  auto withAttrAxes = [&](const char *name, auto reduceGroup) { r.add(name, reduction(reduceGroup, false)); };
  withAttrAxes("ReduceMean", [](const auto &g) { return mean(g); });
  withAttrAxes("ReduceMax", [](const auto &g) { return extremum<true>(g); });
  withAttrAxes("ReduceMin", [](const auto &g) { return extremum<false>(g); });
  withAttrAxes("ReduceProd", [](const auto &g) { return product(g); });
  withAttrAxes("ReduceL1", [](const auto &g) { return l1(g); });
  withAttrAxes("ReduceL2", [](const auto &g) { return l2(g); });
  withAttrAxes("ReduceSumSquare", [](const auto &g) { return sumSquares(g); });
  withAttrAxes("ReduceLogSum", [](const auto &g) { return logSum(g); });
  withAttrAxes("ReduceLogSumExp", [](const auto &g) { return logSumExp(g); });
  r.add("ReduceSum", reduction([](const auto &g) { return sum(g); }, true));

  r.add("ArgMax", argReduction(true));
  r.add("ArgMin", argReduction(false));
  r.add("CumSum", [](const Op &op, const std::vector<const Tensor *> &in) -> std::vector<Tensor> {
    check(in[1]->numel() == 1, "the axis operand must be a scalar");
    return {cumSum(op, *in[0], in[1]->getInt(0))};
  });
}

}  // namespace etac
