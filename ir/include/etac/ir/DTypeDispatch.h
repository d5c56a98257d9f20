// From a runtime element type to C++ types: dispatch() calls a generic lambda
// with a value of the matching C++ type, so one template serves every dtype.
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>
#include <type_traits>

#include "etac/ir/Error.h"
#include "etac/ir/Type.h"

namespace etac {

// Calls f(T{}) with T the C++ type of `dt`. f16/bf16 have no C++ arithmetic
// type: callers convert them (halfToFloat & co. in Tensor.h); the evaluator
// computes them in f32 around each kernel.
template <typename F>
decltype(auto) dispatch(DType dt, F &&f) {
  switch (dt) {
    case DType::F32:
      return f(float{});
    case DType::F64:
      return f(double{});
    case DType::I8:
      return f(int8_t{});
    case DType::I16:
      return f(int16_t{});
    case DType::I32:
      return f(int32_t{});
    case DType::I64:
      return f(int64_t{});
    case DType::U8:
      return f(uint8_t{});
    case DType::U16:
      return f(uint16_t{});
    case DType::U32:
      return f(uint32_t{});
    case DType::U64:
      return f(uint64_t{});
    case DType::Bool:
      return f(bool{});
    default:
      fail("element type ", dtypeName(dt), " is not supported here");
  }
}

// double -> T, saturating at T's range (NaN gives 0) instead of the
// undefined behaviour of an out-of-range conversion.
template <typename T>
T saturatingCast(double v) {
  if constexpr (std::is_floating_point_v<T> || std::is_same_v<T, bool>) {
    return static_cast<T>(v);
  } else {
    if (std::isnan(v)) return 0;
    if (v <= static_cast<double>(std::numeric_limits<T>::lowest())) return std::numeric_limits<T>::lowest();
    if (v >= static_cast<double>(std::numeric_limits<T>::max())) return std::numeric_limits<T>::max();
    return static_cast<T>(v);
  }
}

}  // namespace etac
