// A Halide view of a dense row-major etac Tensor, for the codegen unit tests
// that run kernels by JIT (dim 0 = innermost axis, as the generated library
// passes buffers).
#pragma once

#include <Halide.h>

#include <vector>

#include "etac/ir/Tensor.h"

namespace etac::test {

inline Halide::Buffer<> view(Tensor &t) {
  std::vector<halide_dimension_t> dims;
  int stride = 1;
  for (size_t a = t.rank(); a-- > 0;) {
    dims.push_back({0, static_cast<int32_t>(t.dim(a)), stride, 0});
    stride *= static_cast<int>(t.dim(a));
  }
  Halide::Type ty = t.dtype() == DType::F32    ? Halide::Float(32)
                    : t.dtype() == DType::I64  ? Halide::Int(64)
                    : t.dtype() == DType::BF16 ? Halide::BFloat(16)
                                               : Halide::UInt(8);
  return Halide::Buffer<>(ty, t.raw(), static_cast<int>(dims.size()), dims.data());
}

}  // namespace etac::test
