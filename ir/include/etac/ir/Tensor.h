// A concrete tensor: element type, static shape and a shared, immutable-by-
// convention byte buffer (row-major). Copies share storage, which lets the
// graph's constants and the evaluator's values alias without copying weights.
#pragma once

#include <cstdint>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "etac/ir/Type.h"

namespace etac {

// IEEE half / bfloat16 storage conversions (round to nearest even).
float halfToFloat(uint16_t h);
uint16_t floatToHalf(float f);
float bf16ToFloat(uint16_t h);
uint16_t floatToBf16(float f);

class Tensor {
 public:
  Tensor() = default;
  // Zero-initialised tensor of the given type and shape.
  Tensor(DType dtype, std::vector<int64_t> shape);
  // Tensor viewing external bytes that `owner` keeps alive (e.g. an mmap).
  Tensor(DType dtype, std::vector<int64_t> shape, std::shared_ptr<const void> owner, const void *data);

  template <typename T>
  static Tensor fromVector(DType dtype, std::vector<int64_t> shape, const std::vector<T> &values) {
    return fromBytes(dtype, std::move(shape), values.data());
  }
  static Tensor scalar(DType dtype, double v);
  // Tensor holding a copy of `bytes` (nbytes of the type and shape).
  static Tensor fromBytes(DType dtype, std::vector<int64_t> shape, const void *bytes);
  // A tensor whose contents are unknown: a weight of a graph-only import,
  // never read. It reads as zeros (lazily mapped, so a 28 GB model costs no
  // memory), and passes must neither fold it nor take two placeholders for
  // equal. Copies (castTo, reshaped views) are ordinary tensors.
  static Tensor placeholder(DType dtype, std::vector<int64_t> shape);
  bool isPlaceholder() const { return placeholder_; }

  DType dtype() const { return dtype_; }
  const std::vector<int64_t> &shape() const { return shape_; }
  size_t rank() const { return shape_.size(); }
  int64_t dim(size_t i) const { return shape_[i]; }
  int64_t numel() const { return numel_; }
  size_t nbytes() const { return numel_ * dtypeSize(dtype_); }
  bool defined() const { return data_ != nullptr || numel_ == 0; }
  TensorType type() const;

  const void *raw() const { return data_; }
  void *raw() { return const_cast<void *>(data_); }
  template <typename T>
  const T *data() const {
    return static_cast<const T *>(data_);
  }
  template <typename T>
  T *data() {
    return static_cast<T *>(raw());
  }

  // Element i converted to double / int64 (for shape computations, printing).
  double getDouble(int64_t i) const;
  int64_t getInt(int64_t i) const;
  void setDouble(int64_t i, double v);
  // All elements as int64 (for shape-like tensors).
  std::vector<int64_t> toInts() const;

  // Same data, new shape (numel must match).
  Tensor reshaped(std::vector<int64_t> shape) const;
  // Deep copy converted to another element type (float->int truncates, like
  // C casts; ONNX Cast semantics).
  Tensor castTo(DType to) const;

  bool bitwiseEqual(const Tensor &o) const;
  // Whether every element, converted to double, equals v (true when empty).
  bool allEqual(double v) const;

 private:
  struct Uninitialized {};
  Tensor(DType dtype, std::vector<int64_t> shape, Uninitialized);

  DType dtype_ = DType::F32;
  std::vector<int64_t> shape_;
  int64_t numel_ = 0;
  std::shared_ptr<const void> owner_;
  const void *data_ = nullptr;
  bool placeholder_ = false;
};

// Product of dims, failing loudly on negative dims or int64 overflow.
int64_t checkedNumel(const std::vector<int64_t> &shape);

}  // namespace etac
