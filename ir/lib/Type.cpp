#include "etac/ir/Type.h"

#include <sstream>

#include "etac/ir/Error.h"

namespace etac {

namespace {
struct DTypeInfo {
  DType t;
  const char *name;
  size_t size;
};
constexpr DTypeInfo kDTypes[] = {
    {DType::F32, "f32", 4},   {DType::F64, "f64", 8}, {DType::F16, "f16", 2}, {DType::BF16, "bf16", 2},
    {DType::I8, "i8", 1},     {DType::I16, "i16", 2}, {DType::I32, "i32", 4}, {DType::I64, "i64", 8},
    {DType::U8, "u8", 1},     {DType::U16, "u16", 2}, {DType::U32, "u32", 4}, {DType::U64, "u64", 8},
    {DType::Bool, "bool", 1},
};
const DTypeInfo &info(DType t) {
  return kDTypes[static_cast<int>(t)];
}
}  // namespace

const char *dtypeName(DType t) {
  return info(t).name;
}
size_t dtypeSize(DType t) {
  return info(t).size;
}

std::optional<DType> parseDType(const std::string &s) {
  for (const auto &i : kDTypes)
    if (s == i.name) return i.t;
  return std::nullopt;
}

bool isFloat(DType t) {
  return t == DType::F32 || t == DType::F64 || t == DType::F16 || t == DType::BF16;
}
bool isSigned(DType t) {
  return t == DType::I8 || t == DType::I16 || t == DType::I32 || t == DType::I64;
}

Dim Dim::symbol(const std::string &name) {
  Dim d(0);
  d.terms_[name] = 1;
  return d;
}

int64_t Dim::value() const {
  check(isConstant(), "internal: Dim::value() on non-constant dim ", str());
  return constant_;
}

std::optional<std::string> Dim::asSymbol() const {
  if (unknown_ || constant_ != 0 || terms_.size() != 1 || terms_.begin()->second != 1) return std::nullopt;
  return terms_.begin()->first;
}

std::optional<int64_t> Dim::evaluate(const SymbolBindings &b) const {
  if (unknown_) return std::nullopt;
  int64_t v = constant_;
  for (const auto &[s, c] : terms_) {
    auto it = b.find(s);
    if (it == b.end()) return std::nullopt;
    int64_t term = 0;
    if (__builtin_mul_overflow(c, it->second, &term) || __builtin_add_overflow(v, term, &v))
      return std::nullopt;
  }
  return v;
}

// Dims come from files (ONNX value infos, .etair text), so their arithmetic
// can overflow on hostile input: that is an error, never wrapped-around dims.
[[noreturn]] static void dimOverflow(const Dim &a, const char *op, const Dim &b) {
  fail("dim arithmetic overflows int64: (", a.str(), ") ", op, " (", b.str(), ")");
}

Dim operator+(const Dim &a, const Dim &b) {
  if (a.unknown_ || b.unknown_) return Dim::unknown();
  int64_t k = 0;
  if (__builtin_add_overflow(a.constant_, b.constant_, &k)) dimOverflow(a, "+", b);
  Dim r(k);
  r.terms_ = a.terms_;
  for (const auto &[s, c] : b.terms_) {
    int64_t &rc = r.terms_[s];
    if (__builtin_add_overflow(rc, c, &rc)) dimOverflow(a, "+", b);
    if (rc == 0) r.terms_.erase(s);
  }
  return r;
}

Dim operator-(const Dim &a, const Dim &b) {
  return a + b * Dim(-1);
}

Dim operator*(const Dim &a, const Dim &b) {
  if (a.unknown_ || b.unknown_) return Dim::unknown();
  if (!a.isConstant() && !b.isConstant()) return Dim::unknown();
  const Dim &k = a.isConstant() ? a : b;
  const Dim &e = a.isConstant() ? b : a;
  int64_t f = k.constant_;
  if (f == 0) return Dim(0);
  int64_t rk = 0;
  if (__builtin_mul_overflow(e.constant_, f, &rk)) dimOverflow(a, "*", b);
  Dim r(rk);
  for (const auto &[s, c] : e.terms_)
    if (__builtin_mul_overflow(c, f, &r.terms_[s])) dimOverflow(a, "*", b);
  return r;
}

Dim Dim::divExact(int64_t d) const {
  if (unknown_ || d == 0) return Dim::unknown();
  if (d == -1) return *this * Dim(-1);  // INT64_MIN % -1 and / -1 are undefined
  if (constant_ % d != 0) return Dim::unknown();
  Dim r(constant_ / d);
  for (const auto &[s, c] : terms_) {
    if (c % d != 0) return Dim::unknown();
    r.terms_[s] = c / d;
  }
  return r;
}

bool Dim::operator==(const Dim &o) const {
  // Two unknown dims are not known to be equal, but for comparing types
  // structurally (printer round trip, tests) `?` equals `?`.
  return unknown_ == o.unknown_ && constant_ == o.constant_ && terms_ == o.terms_;
}

std::string Dim::str() const {
  if (unknown_) return "?";
  std::ostringstream os;
  bool first = true;
  for (const auto &[s, c] : terms_) {
    if (c < 0)
      os << "-";
    else if (!first)
      os << "+";
    // |c| as unsigned: -INT64_MIN does not fit in int64.
    uint64_t mag = c < 0 ? 0 - static_cast<uint64_t>(c) : static_cast<uint64_t>(c);
    if (mag != 1) os << mag << "*";
    os << s;
    first = false;
  }
  if (first)
    os << constant_;
  else if (constant_ > 0)
    os << "+" << constant_;
  else if (constant_ < 0)
    os << constant_;
  return os.str();
}

bool TensorType::isStatic() const {
  if (!ranked) return false;
  for (const auto &d : dims)
    if (!d.isConstant()) return false;
  return true;
}

std::optional<int64_t> TensorType::numElements() const {
  if (!isStatic()) return std::nullopt;
  int64_t n = 1;
  for (const auto &d : dims)
    if (__builtin_mul_overflow(n, d.value(), &n)) return std::nullopt;
  return n;
}

bool TensorType::operator==(const TensorType &o) const {
  return dtype == o.dtype && ranked == o.ranked && dims == o.dims;
}

std::string TensorType::str() const {
  std::string s = dtypeName(dtype);
  if (!ranked) return s + "[*]";
  s += "[";
  for (size_t i = 0; i < dims.size(); ++i) {
    if (i) s += ",";
    s += dims[i].str();
  }
  return s + "]";
}

}  // namespace etac
