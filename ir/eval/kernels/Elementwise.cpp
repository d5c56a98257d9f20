// Reference kernels of the Elementwise family. Every op is an elementwise
// function applied through one broadcasting driver (broadcastMap), so each op
// below is just its scalar function and the element types it accepts.
#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <limits>
#include <tuple>
#include <type_traits>
#include <utility>

#include "EvalUtil.h"
#include "etac/ir/OpRegistry.h"

namespace etac {
namespace {

// ---- element types ----

// The element type classes of the op definitions (lib/ops/Elementwise.cpp);
// a kernel is instantiated only for the types its class admits.
enum class Types { Float, Signed, Numeric, Unsigned, Bool, Any };

template <Types C, typename T>
constexpr bool admits() {
  constexpr bool isBool = std::is_same_v<T, bool>;
  switch (C) {
    case Types::Float:
      return std::is_floating_point_v<T>;
    case Types::Signed:
      return std::is_signed_v<T>;
    case Types::Numeric:
      return !isBool;
    case Types::Unsigned:
      return std::is_unsigned_v<T> && !isBool;
    case Types::Bool:
      return isBool;
    case Types::Any:
      return true;
  }
  return false;
}

// dispatch() restricted to class C; f(T{}) must return a Tensor.
template <Types C, typename F>
Tensor dispatchIn(DType dt, F &&f) {
  return dispatch(dt, [&](auto tag) -> Tensor {
    if constexpr (admits<C, decltype(tag)>())
      return f(tag);
    else
      fail("element type ", dtypeName(dt), " is not supported by this op");
  });
}

template <typename T>
constexpr DType dtypeOf() {
  if constexpr (std::is_same_v<T, float>)
    return DType::F32;
  else if constexpr (std::is_same_v<T, double>)
    return DType::F64;
  else if constexpr (std::is_same_v<T, int8_t>)
    return DType::I8;
  else if constexpr (std::is_same_v<T, int16_t>)
    return DType::I16;
  else if constexpr (std::is_same_v<T, int32_t>)
    return DType::I32;
  else if constexpr (std::is_same_v<T, int64_t>)
    return DType::I64;
  else if constexpr (std::is_same_v<T, uint8_t>)
    return DType::U8;
  else if constexpr (std::is_same_v<T, uint16_t>)
    return DType::U16;
  else if constexpr (std::is_same_v<T, uint32_t>)
    return DType::U32;
  else if constexpr (std::is_same_v<T, uint64_t>)
    return DType::U64;
  else {
    static_assert(std::is_same_v<T, bool>, "no DType for this C++ type");
    return DType::Bool;
  }
}

// The result element type of a scalar function on T: bool for predicates,
// otherwise T (integer promotion inside the function must not leak out).
template <typename T, typename F, typename... Args>
using ResultOf = std::conditional_t<std::is_same_v<std::invoke_result_t<F, Args...>, bool>, bool, T>;

// Integer arithmetic wraps around (two's complement) as in ONNX runtimes. It
// is done in an unsigned type at least as wide as int, because signed
// overflow, and overflow of small unsigned types promoted to int, are
// undefined behaviour in C++.
template <typename T, typename BinOp>
T wrapping(T a, T b, BinOp op) {
  if constexpr (std::is_integral_v<T>) {
    using U = std::conditional_t<(sizeof(T) < sizeof(unsigned)), unsigned, std::make_unsigned_t<T>>;
    return static_cast<T>(op(static_cast<U>(a), static_cast<U>(b)));
  } else {
    return op(a, b);
  }
}

template <typename T>
T negate(T x) {
  return wrapping(T(0), x, std::minus<>{});
}

template <typename T>
bool isNaN(T x) {
  if constexpr (std::is_floating_point_v<T>)
    return std::isnan(x);
  else
    return false;
}

// ---- broadcasting ----

// How to walk the output and N broadcast inputs together: the output dims and
// for each input its stride along each of them (0 where it is broadcast).
// Size-1 dims are dropped and adjacent dims merged where every input walks
// them contiguously, so equal shapes become one loop and a bias added along
// the last dim becomes two.
template <size_t N>
struct BroadcastPlan {
  std::vector<int64_t> dims;
  std::array<std::vector<int64_t>, N> strides;
};

template <size_t N>
BroadcastPlan<N> planBroadcast(const std::vector<int64_t> &out,
                               const std::array<const std::vector<int64_t> *, N> &ins) {
  size_t rank = out.size();
  std::array<std::vector<int64_t>, N> full;
  for (size_t k = 0; k < N; ++k) {
    const std::vector<int64_t> &in = *ins[k];
    full[k].assign(rank, 0);
    int64_t stride = 1;
    for (size_t i = in.size(); i-- > 0;) {
      if (in[i] != 1) full[k][rank - in.size() + i] = stride;
      stride *= in[i];
    }
  }
  BroadcastPlan<N> p;
  for (size_t d = 0; d < rank; ++d) {
    if (out[d] == 1) continue;
    bool merge = !p.dims.empty();
    for (size_t k = 0; k < N && merge; ++k) merge = p.strides[k].back() == full[k][d] * out[d];
    if (merge) {
      p.dims.back() *= out[d];
      for (size_t k = 0; k < N; ++k) p.strides[k].back() = full[k][d];
    } else {
      p.dims.push_back(out[d]);
      for (size_t k = 0; k < N; ++k) p.strides[k].push_back(full[k][d]);
    }
  }
  return p;
}

// Calls f(o, idx) for every output element o in row-major order, idx[k]
// being the flat index of the matching element of input k.
template <size_t N, typename F>
void forEachBroadcast(const BroadcastPlan<N> &p, F &&f) {
  if (p.dims.empty()) {  // a single element
    f(int64_t{0}, std::array<int64_t, N>{});
    return;
  }
  size_t last = p.dims.size() - 1;
  int64_t inner = p.dims[last], outer = 1;
  for (size_t d = 0; d < last; ++d) outer *= p.dims[d];
  std::array<int64_t, N> innerStride, base{};
  for (size_t k = 0; k < N; ++k) innerStride[k] = p.strides[k][last];
  std::vector<int64_t> counter(last, 0);
  for (int64_t o = 0; o < outer; ++o) {
    std::array<int64_t, N> idx = base;
    for (int64_t j = 0; j < inner; ++j) {
      f(o * inner + j, idx);
      for (size_t k = 0; k < N; ++k) idx[k] += innerStride[k];
    }
    for (size_t d = last; d-- > 0;) {  // odometer over the outer dims
      for (size_t k = 0; k < N; ++k) base[k] += p.strides[k][d];
      if (++counter[d] < p.dims[d]) break;
      for (size_t k = 0; k < N; ++k) base[k] -= p.strides[k][d] * p.dims[d];
      counter[d] = 0;
    }
  }
}

// out = f(in0, in1, ...) elementwise over the broadcast of the inputs, whose
// element types are Ts...; R is the result element type.
template <typename R, typename... Ts, typename F>
Tensor broadcastMap(F f, const std::array<const Tensor *, sizeof...(Ts)> &ins) {
  constexpr size_t N = sizeof...(Ts);
  std::vector<std::vector<int64_t>> shapes;
  std::array<const std::vector<int64_t> *, N> shapePtrs;
  for (size_t k = 0; k < N; ++k) {
    shapes.push_back(ins[k]->shape());
    shapePtrs[k] = &ins[k]->shape();
  }
  Tensor out(dtypeOf<R>(), eval::broadcastShape(shapes));
  if (out.numel() == 0) return out;
  R *o = out.data<R>();
  BroadcastPlan<N> plan = planBroadcast<N>(out.shape(), shapePtrs);
  [&]<size_t... K>(std::index_sequence<K...>) {
    std::tuple<const Ts *...> data{ins[K]->template data<Ts>()...};
    forEachBroadcast<N>(plan, [&](int64_t i, const std::array<int64_t, N> &idx) {
      o[i] = static_cast<R>(f(std::get<K>(data)[idx[K]]...));
    });
  }
  (std::index_sequence_for<Ts...>{});
  return out;
}

// ---- kernel builders ----

// The present operands from `first` on must share an element type. The type
// functions ensure it; it is checked again because a mismatch would make the
// kernel misread memory.
void requireSameDType(const std::vector<const Tensor *> &in, size_t first = 0) {
  for (size_t i = first + 1; i < in.size(); ++i)
    if (in[i] && in[i]->dtype() != in[first]->dtype())
      fail("operands must have the same element type, got ", dtypeName(in[first]->dtype()), " and ",
           dtypeName(in[i]->dtype()));
}

// A unary kernel for the types of class C; makeFn(op) returns the scalar
// function (generic over the element type), reading the op's attributes.
template <Types C, typename MakeFn>
EvalKernel unaryKernel(MakeFn makeFn) {
  return [makeFn](const Op &op, const std::vector<const Tensor *> &in) -> std::vector<Tensor> {
    auto fn = makeFn(op);
    const Tensor &x = *in[0];
    return {dispatchIn<C>(x.dtype(), [&](auto tag) {
      using T = decltype(tag);
      return broadcastMap<ResultOf<T, decltype(fn), T>, T>(fn, {&x});
    })};
  };
}

// Same, for a function without attributes.
template <Types C, typename Fn>
EvalKernel unary(Fn fn) {
  return unaryKernel<C>([fn](const Op &) { return fn; });
}

// A broadcasting binary kernel on two operands of one type of class C.
template <Types C, typename MakeFn>
EvalKernel binaryKernel(MakeFn makeFn) {
  return [makeFn](const Op &op, const std::vector<const Tensor *> &in) -> std::vector<Tensor> {
    requireSameDType(in);
    auto fn = makeFn(op);
    const Tensor &a = *in[0], &b = *in[1];
    return {dispatchIn<C>(a.dtype(), [&](auto tag) {
      using T = decltype(tag);
      return broadcastMap<ResultOf<T, decltype(fn), T, T>, T, T>(fn, {&a, &b});
    })};
  };
}

template <Types C, typename Fn>
EvalKernel binary(Fn fn) {
  return binaryKernel<C>([fn](const Op &) { return fn; });
}

// A variadic broadcasting kernel folding the operands with fn; `finish`
// post-processes the fold given the operand count (Mean divides).
template <Types C, typename Fn, typename Finish>
EvalKernel variadic(Fn fn, Finish finish) {
  return [fn, finish](const Op &, const std::vector<const Tensor *> &in) -> std::vector<Tensor> {
    requireSameDType(in);
    return {dispatchIn<C>(in[0]->dtype(), [&](auto tag) {
      using T = decltype(tag);
      Tensor acc = *in[0];
      for (size_t i = 1; i < in.size(); ++i) acc = broadcastMap<T, T, T>(fn, {&acc, in[i]});
      return finish(tag, acc, in.size());
    })};
  };
}

// ---- scalar functions ----

template <typename T>
T hardSigmoid(T x, T alpha, T beta) {
  T y = alpha * x + beta;
  return y < T(0) ? T(0) : y > T(1) ? T(1) : y;
}

// The greater (less) of a and b; NaN if either is, like numpy's maximum.
template <typename T>
T maxOf(T a, T b) {
  return isNaN(b) ? b : a < b ? b : a;
}
template <typename T>
T minOf(T a, T b) {
  return isNaN(b) ? b : b < a ? b : a;
}

// Integer division truncating toward zero, as in C.
template <typename T>
T divide(T a, T b) {
  if constexpr (std::is_integral_v<T>) {
    check(b != 0, "integer division by zero");
    if constexpr (std::is_signed_v<T>)
      if (b == -1) return negate(a);  // INT_MIN / -1 overflows: wrap
  }
  return a / b;
}

// Remainder with the sign of the divisor (numpy mod), or of the dividend
// (C fmod) when `cStyle`.
template <typename T>
T remainder(T a, T b, bool cStyle) {
  T r;
  if constexpr (std::is_integral_v<T>) {
    check(b != 0, "integer modulo by zero");
    if constexpr (std::is_signed_v<T>)
      if (b == -1) return 0;  // INT_MIN % -1 overflows
    r = a % b;
  } else {
    r = std::fmod(a, b);
  }
  if constexpr (std::is_signed_v<T>)
    if (!cStyle && r != 0 && (r < 0) != (b < 0)) r += b;
  return r;
}

// Integer power by squaring (wrapping); negative exponents truncate 1/x^-e.
template <typename T, typename E>
T intPow(T x, E e) {
  if constexpr (std::is_signed_v<E>) {
    if (e < 0) {
      check(x != 0, "integer Pow of 0 to a negative power");
      if (x == 1) return 1;
      if constexpr (std::is_signed_v<T>)
        if (x == -1) return e % 2 == 0 ? 1 : -1;
      return 0;
    }
  }
  T r = 1;
  for (; e != 0; e /= 2) {
    if (e % 2 != 0) r = wrapping(r, x, std::multiplies<>{});
    x = wrapping(x, x, std::multiplies<>{});
  }
  return r;
}

template <typename T, typename E>
T power(T x, E e) {
  if constexpr (std::is_integral_v<T> && std::is_integral_v<E>)
    return intPow(x, e);
  else if constexpr (std::is_floating_point_v<T>)
    return std::pow(x, static_cast<T>(e));
  else
    return saturatingCast<T>(std::pow(static_cast<double>(x), static_cast<double>(e)));
}

// ---- registration ----

void registerUnary(EvalKernelRegistry &r) {
  r.add("Abs", unary<Types::Numeric>([](auto x) {
          using T = decltype(x);
          if constexpr (std::is_unsigned_v<T>)
            return x;
          else if constexpr (std::is_floating_point_v<T>)
            return std::abs(x);
          else
            return x < 0 ? negate(x) : x;
        }));
  r.add("Neg", unary<Types::Signed>([](auto x) { return negate(x); }));
  r.add("Sqrt", unary<Types::Float>([](auto x) { return std::sqrt(x); }));
  r.add("Reciprocal", unary<Types::Float>([](auto x) { return 1 / x; }));
  r.add("Exp", unary<Types::Float>([](auto x) { return std::exp(x); }));
  r.add("Log", unary<Types::Float>([](auto x) { return std::log(x); }));
  // Integers go through double (erf's integral overloads); ONNX allows them.
  r.add("Erf", unary<Types::Numeric>([](auto x) { return std::erf(x); }));
  r.add("Tanh", unary<Types::Float>([](auto x) { return std::tanh(x); }));
  r.add("Sigmoid", unary<Types::Float>([](auto x) { return 1 / (1 + std::exp(-x)); }));
  r.add("Sin", unary<Types::Float>([](auto x) { return std::sin(x); }));
  r.add("Cos", unary<Types::Float>([](auto x) { return std::cos(x); }));
  r.add("Tan", unary<Types::Float>([](auto x) { return std::tan(x); }));
  r.add("Asin", unary<Types::Float>([](auto x) { return std::asin(x); }));
  r.add("Acos", unary<Types::Float>([](auto x) { return std::acos(x); }));
  r.add("Atan", unary<Types::Float>([](auto x) { return std::atan(x); }));
  r.add("Sinh", unary<Types::Float>([](auto x) { return std::sinh(x); }));
  r.add("Cosh", unary<Types::Float>([](auto x) { return std::cosh(x); }));
  r.add("Asinh", unary<Types::Float>([](auto x) { return std::asinh(x); }));
  r.add("Acosh", unary<Types::Float>([](auto x) { return std::acosh(x); }));
  r.add("Atanh", unary<Types::Float>([](auto x) { return std::atanh(x); }));
  // Written so that NaN passes through.
  r.add("Relu", unary<Types::Signed>([](auto x) { return x < 0 ? decltype(x)(0) : x; }));
  r.add("LeakyRelu", unaryKernel<Types::Float>([](const Op &op) {
          return [alpha = attrFloat(op, "alpha")](auto x) { return x < 0 ? decltype(x)(alpha) * x : x; };
        }));
  r.add("Elu", unaryKernel<Types::Float>([](const Op &op) {
          return [alpha = attrFloat(op, "alpha")](auto x) {
            return x < 0 ? decltype(x)(alpha) * std::expm1(x) : x;
          };
        }));
  // The defaults are the float32 values ONNX specifies.
  r.add("Selu", unaryKernel<Types::Float>([](const Op &op) {
          return [alpha = attrFloat(op, "alpha"), gamma = attrFloat(op, "gamma")](auto x) {
            using T = decltype(x);
            return T(gamma) * (x <= 0 ? T(alpha) * std::expm1(x) : x);
          };
        }));
  // max(0,x) + min(0, alpha*(e^(x/alpha)-1)): only one term is non-zero.
  r.add("Celu", unaryKernel<Types::Float>([](const Op &op) {
          return [alpha = attrFloat(op, "alpha")](auto x) {
            using T = decltype(x);
            return x >= 0 ? x : T(alpha) * std::expm1(x / T(alpha));
          };
        }));
  r.add("HardSigmoid", unaryKernel<Types::Float>([](const Op &op) {
          return [alpha = attrFloat(op, "alpha"), beta = attrFloat(op, "beta")](auto x) {
            using T = decltype(x);
            return hardSigmoid(x, T(alpha), T(beta));
          };
        }));
  r.add("HardSwish", unary<Types::Float>([](auto x) {
          using T = decltype(x);
          return x * hardSigmoid(x, T(1) / 6, T(0.5));
        }));
  // log(e^x + 1), arranged not to overflow for large x.
  r.add("Softplus", unary<Types::Float>([](auto x) {
          return x > 0 ? x + std::log1p(std::exp(-x)) : std::log1p(std::exp(x));
        }));
  r.add("Softsign", unary<Types::Float>([](auto x) { return x / (1 + std::abs(x)); }));
  r.add("Shrink", unaryKernel<Types::Float>([](const Op &op) {
          return [lambd = attrFloat(op, "lambd"), bias = attrFloat(op, "bias")](auto x) {
            using T = decltype(x);
            return x < T(-lambd) ? x + T(bias) : x > T(lambd) ? x - T(bias) : T(0);
          };
        }));
  r.add("ThresholdedRelu", unaryKernel<Types::Float>([](const Op &op) {
          return [alpha = attrFloat(op, "alpha")](auto x) {
            using T = decltype(x);
            return x > T(alpha) ? x : T(0);
          };
        }));
  r.add("Floor", unary<Types::Float>([](auto x) { return std::floor(x); }));
  r.add("Ceil", unary<Types::Float>([](auto x) { return std::ceil(x); }));
  // nearbyint rounds half to even in the default rounding mode, which etac
  // never changes.
  r.add("Round", unary<Types::Float>([](auto x) { return std::nearbyint(x); }));
  r.add("Sign", unary<Types::Numeric>([](auto x) {
          using T = decltype(x);
          if constexpr (std::is_unsigned_v<T>)
            return T(x != 0);
          else
            return isNaN(x) ? x : T((x > 0) - (x < 0));
        }));
  r.add("Not", unary<Types::Bool>([](bool x) { return !x; }));
  r.add("IsNaN", unary<Types::Float>([](auto x) { return std::isnan(x); }));
  r.add("IsInf", unaryKernel<Types::Float>([](const Op &op) {
          return [neg = op.getInt("detect_negative", 1) != 0, pos = op.getInt("detect_positive", 1) != 0](
                     auto x) { return std::isinf(x) && (x > 0 ? pos : neg); };
        }));
}

void registerBinary(EvalKernelRegistry &r) {
  r.add("Add", binary<Types::Numeric>([](auto a, auto b) { return wrapping(a, b, std::plus<>{}); }));
  r.add("Sub", binary<Types::Numeric>([](auto a, auto b) { return wrapping(a, b, std::minus<>{}); }));
  r.add("Mul", binary<Types::Numeric>([](auto a, auto b) { return wrapping(a, b, std::multiplies<>{}); }));
  r.add("Div", binary<Types::Numeric>([](auto a, auto b) { return divide(a, b); }));
  r.add("Mod", binaryKernel<Types::Numeric>([](const Op &op) {
          return [cStyle = op.getInt("fmod", 0) != 0](auto a, auto b) { return remainder(a, b, cStyle); };
        }));
  // Shifting by the bit width or more gives 0 (undefined in C++).
  r.add("BitShift", binaryKernel<Types::Unsigned>([](const Op &op) {
          return [left = op.getString("direction", "") == "LEFT"](auto x, auto n) {
            using T = decltype(x);
            if (n >= std::numeric_limits<T>::digits) return T(0);
            return T(left ? x << n : x >> n);
          };
        }));
  r.add("Equal", binary<Types::Any>([](auto a, auto b) { return a == b; }));
  r.add("Less", binary<Types::Numeric>([](auto a, auto b) { return a < b; }));
  r.add("Greater", binary<Types::Numeric>([](auto a, auto b) { return a > b; }));
  r.add("LessOrEqual", binary<Types::Numeric>([](auto a, auto b) { return a <= b; }));
  r.add("GreaterOrEqual", binary<Types::Numeric>([](auto a, auto b) { return a >= b; }));
  r.add("And", binary<Types::Bool>([](bool a, bool b) { return a && b; }));
  r.add("Or", binary<Types::Bool>([](bool a, bool b) { return a || b; }));
  r.add("Xor", binary<Types::Bool>([](bool a, bool b) { return a != b; }));

  auto asIs = [](auto, const Tensor &acc, size_t) { return acc; };
  r.add("Max", variadic<Types::Numeric>([](auto a, auto b) { return maxOf(a, b); }, asIs));
  r.add("Min", variadic<Types::Numeric>([](auto a, auto b) { return minOf(a, b); }, asIs));
  r.add("Sum", variadic<Types::Float>([](auto a, auto b) { return a + b; }, asIs));
  r.add("Mean", variadic<Types::Float>([](auto a, auto b) { return a + b; },
                                       [](auto tag, const Tensor &sum, size_t n) {
                                         using T = decltype(tag);
                                         T count = static_cast<T>(n);
                                         return broadcastMap<T, T>([count](T s) { return s / count; },
                                                                   {&sum});
                                       }));

  // The base and the exponent may have different types; the result has the base's.
  r.add("Pow", [](const Op &, const std::vector<const Tensor *> &in) -> std::vector<Tensor> {
    const Tensor &x = *in[0], &y = *in[1];
    return {dispatchIn<Types::Numeric>(x.dtype(), [&](auto base) {
      using T = decltype(base);
      return dispatchIn<Types::Numeric>(y.dtype(), [&](auto exponent) {
        using E = decltype(exponent);
        return broadcastMap<T, T, E>([](T a, E b) { return power(a, b); }, {&x, &y});
      });
    })};
  });
}

void registerSelections(EvalKernelRegistry &r) {
  // The slope broadcasts to the input, never the other way.
  r.add("PRelu", [prelu = binary<Types::Numeric>([](auto x, auto slope) {
                    return x < 0 ? wrapping(slope, x, std::multiplies<>{}) : x;
                  })](const Op &op, const std::vector<const Tensor *> &in) {
    std::vector<Tensor> out = prelu(op, in);
    check(out[0].shape() == in[0]->shape(), "slope does not broadcast to the input's shape");
    return out;
  });

  r.add("Where", [](const Op &, const std::vector<const Tensor *> &in) -> std::vector<Tensor> {
    const Tensor &cond = *in[0], &x = *in[1], &y = *in[2];
    check(cond.dtype() == DType::Bool, "condition must be bool");
    requireSameDType(in, 1);
    return {dispatchIn<Types::Any>(x.dtype(), [&](auto tag) {
      using T = decltype(tag);
      return broadcastMap<T, bool, T, T>([](bool c, T a, T b) { return c ? a : b; }, {&cond, &x, &y});
    })};
  });

  // min(max(x, lo), hi): with lo > hi everything becomes hi; NaN passes.
  r.add("Clip", [](const Op &, const std::vector<const Tensor *> &in) -> std::vector<Tensor> {
    const Tensor &x = *in[0];
    requireSameDType(in);
    return {dispatchIn<Types::Numeric>(x.dtype(), [&](auto tag) {
      using T = decltype(tag);
      using Limits = std::numeric_limits<T>;
      auto bound = [&](size_t i, T absent) {
        if (i >= in.size() || !in[i]) return absent;
        check(in[i]->numel() == 1, "Clip bounds must be scalars");
        return in[i]->template data<T>()[0];
      };
      T lo = bound(1, Limits::has_infinity ? -Limits::infinity() : Limits::lowest());
      T hi = bound(2, Limits::has_infinity ? Limits::infinity() : Limits::max());
      return broadcastMap<T, T>(
          [lo, hi](T v) {
            T t = v < lo ? lo : v;
            return t > hi ? hi : t;
          },
          {&x});
    })};
  });
}

void registerConversions(EvalKernelRegistry &r) {
  r.add("Cast", [](const Op &op, const std::vector<const Tensor *> &in) -> std::vector<Tensor> {
    return {in[0]->castTo(op.getType("to"))};
  });
  r.add("CastLike", [](const Op &, const std::vector<const Tensor *> &in) -> std::vector<Tensor> {
    return {in[0]->castTo(in[1]->dtype())};
  });
  // Identity is a view: Tensor.cpp registers it with the other views.
  // Inference mode, or training with ratio 0: the output is the input and
  // the mask is all true.
  r.add("Dropout", [](const Op &op, const std::vector<const Tensor *> &in) -> std::vector<Tensor> {
    const Tensor *ratio = in.size() > 1 ? in[1] : nullptr;
    const Tensor *training = in.size() > 2 ? in[2] : nullptr;
    if (training && training->getInt(0) != 0)
      check(ratio && ratio->getDouble(0) == 0.0,
            "training-mode Dropout with a non-zero ratio is random and not supported");
    std::vector<Tensor> out = {*in[0]};
    if (op.outputs.size() > 1) {
      Tensor mask(DType::Bool, in[0]->shape());
      std::fill_n(mask.data<bool>(), mask.numel(), true);
      out.push_back(mask);
    }
    return out;
  });
}

}  // namespace

void registerElementwiseKernels(EvalKernelRegistry &r) {
  registerUnary(r);
  registerBinary(r);
  registerSelections(r);
  registerConversions(r);
}

}  // namespace etac
