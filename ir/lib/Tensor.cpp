#include "etac/ir/Tensor.h"

#include <sys/mman.h>

#include <cmath>

#include "etac/ir/DTypeDispatch.h"
#include "etac/ir/Error.h"

namespace etac {

float halfToFloat(uint16_t h) {
  uint32_t sign = (h & 0x8000u) << 16, exp = (h >> 10) & 0x1f, mant = h & 0x3ff;
  uint32_t bits;
  if (exp == 0) {
    if (mant == 0) {
      bits = sign;
    } else {  // subnormal: normalise
      int e = -1;
      do {
        ++e;
        mant <<= 1;
      } while (!(mant & 0x400));
      bits = sign | ((127 - 15 - e) << 23) | ((mant & 0x3ff) << 13);
    }
  } else if (exp == 31) {
    bits = sign | 0x7f800000u | (mant << 13);
  } else {
    bits = sign | ((exp + 127 - 15) << 23) | (mant << 13);
  }
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

uint16_t floatToHalf(float f) {
  uint32_t x;
  std::memcpy(&x, &f, 4);
  uint16_t sign = (x >> 16) & 0x8000;
  uint32_t absx = x & 0x7fffffffu;
  if (absx >= 0x7f800000u)  // inf or nan
    return sign | 0x7c00 | (absx > 0x7f800000u ? 0x200 : 0);
  if (absx >= 0x477ff000u) return sign | 0x7c00;  // rounds to inf
  if (absx < 0x38800000u) {                       // subnormal or zero in half
    // Scale so the half subnormal grid has spacing 1 and round to even.
    float a;
    std::memcpy(&a, &absx, 4);
    float scaled = a * 16777216.0f;  // 2^24
    return sign | static_cast<uint16_t>(std::nearbyint(scaled));
  }
  uint32_t mant = absx & 0x7fffff, exp = (absx >> 23) - 127 + 15;
  uint32_t h = (exp << 10) | (mant >> 13);
  uint32_t rest = mant & 0x1fff;
  if (rest > 0x1000 || (rest == 0x1000 && (h & 1))) ++h;  // may carry into exp: fine
  return sign | static_cast<uint16_t>(h);
}

float bf16ToFloat(uint16_t h) {
  uint32_t bits = static_cast<uint32_t>(h) << 16;
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

uint16_t floatToBf16(float f) {
  uint32_t x;
  std::memcpy(&x, &f, 4);
  if ((x & 0x7fffffffu) > 0x7f800000u) return static_cast<uint16_t>((x >> 16) | 0x40);
  uint32_t lsb = (x >> 16) & 1;
  x += 0x7fff + lsb;
  return static_cast<uint16_t>(x >> 16);
}

int64_t checkedNumel(const std::vector<int64_t> &shape) {
  int64_t n = 1;
  for (int64_t d : shape) {
    check(d >= 0, "negative dimension ", d, " in tensor shape");
    check(!__builtin_mul_overflow(n, d, &n), "tensor element count overflows int64");
  }
  return n;
}

Tensor::Tensor(DType dtype, std::vector<int64_t> shape, Uninitialized)
    : dtype_(dtype), shape_(std::move(shape)), numel_(checkedNumel(shape_)) {
  size_t bytes = 0;
  check(!__builtin_mul_overflow(static_cast<size_t>(numel_), dtypeSize(dtype_), &bytes),
        "tensor byte size overflows");
  // Over-allocate a little so zero-sized tensors still get a non-null pointer.
  auto buf = std::make_shared_for_overwrite<uint8_t[]>(bytes + 8);
  data_ = buf.get();
  owner_ = std::shared_ptr<const void>(buf, buf.get());
}

Tensor::Tensor(DType dtype, std::vector<int64_t> shape) : Tensor(dtype, std::move(shape), Uninitialized{}) {
  std::memset(raw(), 0, nbytes());
}

Tensor Tensor::placeholder(DType dtype, std::vector<int64_t> shape) {
  Tensor t;
  t.dtype_ = dtype;
  t.shape_ = std::move(shape);
  t.numel_ = checkedNumel(t.shape_);
  size_t bytes = 0;
  check(!__builtin_mul_overflow(static_cast<size_t>(t.numel_), dtypeSize(dtype), &bytes),
        "tensor byte size overflows");
  bytes += 8;  // non-null even when empty
  // Untouched anonymous pages read as zeros and take no memory.
  void *p = mmap(nullptr, bytes, PROT_READ, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
  check(p != MAP_FAILED, "cannot map ", bytes, " bytes for a placeholder tensor");
  t.owner_ = std::shared_ptr<const void>(p, [bytes](const void *q) { munmap(const_cast<void *>(q), bytes); });
  t.data_ = p;
  t.placeholder_ = true;
  return t;
}

Tensor Tensor::fromBytes(DType dtype, std::vector<int64_t> shape, const void *bytes) {
  Tensor t(dtype, std::move(shape), Uninitialized{});
  // An empty vector's data() may be null, and memcpy from null is undefined
  // even for 0 bytes (UBSan).
  if (t.nbytes()) std::memcpy(t.raw(), bytes, t.nbytes());
  return t;
}

Tensor::Tensor(DType dtype, std::vector<int64_t> shape, std::shared_ptr<const void> owner, const void *data)
    : dtype_(dtype),
      shape_(std::move(shape)),
      numel_(checkedNumel(shape_)),
      owner_(std::move(owner)),
      data_(data) {}

Tensor Tensor::scalar(DType dtype, double v) {
  Tensor t(dtype, {});
  t.setDouble(0, v);
  return t;
}

TensorType Tensor::type() const {
  std::vector<Dim> dims(shape_.begin(), shape_.end());
  return TensorType(dtype_, std::move(dims));
}

double Tensor::getDouble(int64_t i) const {
  if (dtype_ == DType::F16) return halfToFloat(data<uint16_t>()[i]);
  if (dtype_ == DType::BF16) return bf16ToFloat(data<uint16_t>()[i]);
  return dispatch(dtype_, [&](auto tag) { return static_cast<double>(data<decltype(tag)>()[i]); });
}

int64_t Tensor::getInt(int64_t i) const {
  if (isFloat(dtype_)) return static_cast<int64_t>(getDouble(i));
  return dispatch(dtype_, [&](auto tag) { return static_cast<int64_t>(data<decltype(tag)>()[i]); });
}

void Tensor::setDouble(int64_t i, double v) {
  if (dtype_ == DType::F16) {
    data<uint16_t>()[i] = floatToHalf(static_cast<float>(v));
    return;
  }
  if (dtype_ == DType::BF16) {
    data<uint16_t>()[i] = floatToBf16(static_cast<float>(v));
    return;
  }
  dispatch(dtype_, [&](auto tag) {
    using T = decltype(tag);
    data<T>()[i] = saturatingCast<T>(v);
  });
}

std::vector<int64_t> Tensor::toInts() const {
  std::vector<int64_t> r(numel_);
  for (int64_t i = 0; i < numel_; ++i) r[i] = getInt(i);
  return r;
}

Tensor Tensor::reshaped(std::vector<int64_t> shape) const {
  check(checkedNumel(shape) == numel_, "internal: reshape changes element count");
  Tensor t = *this;
  t.shape_ = std::move(shape);
  return t;
}

Tensor Tensor::castTo(DType to) const {
  Tensor r(to, shape_);
  if (to == dtype_) {
    std::memcpy(r.raw(), raw(), nbytes());
    return r;
  }
  bool intToInt = !isFloat(dtype_) && !isFloat(to);
  for (int64_t i = 0; i < numel_; ++i) {
    if (intToInt) {
      int64_t v = getInt(i);
      dispatch(to, [&](auto tag) {
        using T = decltype(tag);
        r.data<T>()[i] = static_cast<T>(v);
      });
    } else if (to == DType::Bool) {
      r.data<bool>()[i] = getDouble(i) != 0.0;
    } else {
      r.setDouble(i, getDouble(i));
    }
  }
  return r;
}

bool Tensor::bitwiseEqual(const Tensor &o) const {
  return dtype_ == o.dtype_ && shape_ == o.shape_ && std::memcmp(raw(), o.raw(), nbytes()) == 0;
}

bool Tensor::allEqual(double v) const {
  for (int64_t i = 0; i < numel_; ++i)
    if (getDouble(i) != v) return false;
  return true;
}

}  // namespace etac
