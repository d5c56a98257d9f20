// Value types of the IR: an element type plus a shape whose dims are affine
// expressions over named symbols (`text_len`, `text_len+96`, `2*n`), constants,
// or unknown (`?`). Affine is enough for what transformer graphs do to the
// dynamic sequence length (concat, slice by constants, reshape by constants)
// and keeps equality decidable.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace etac {

enum class DType : uint8_t {
  F32,
  F64,
  F16,
  BF16,
  I8,
  I16,
  I32,
  I64,
  U8,
  U16,
  U32,
  U64,
  Bool,
};

const char *dtypeName(DType t);  // "f32"
std::optional<DType> parseDType(const std::string &s);
size_t dtypeSize(DType t);  // bytes per element
bool isFloat(DType t);
bool isSigned(DType t);  // signed integer types

using SymbolBindings = std::map<std::string, int64_t>;

class Dim {
 public:
  Dim() : unknown_(true) {}
  Dim(int64_t c) : constant_(c) {}  // NOLINT: implicit from integers is intended
  static Dim symbol(const std::string &name);
  static Dim unknown() { return Dim(); }

  bool isUnknown() const { return unknown_; }
  bool isConstant() const { return !unknown_ && terms_.empty(); }
  int64_t value() const;  // requires isConstant()
  // A bare symbol with coefficient 1 and no constant part.
  std::optional<std::string> asSymbol() const;
  const std::map<std::string, int64_t> &terms() const { return terms_; }
  int64_t constantPart() const { return constant_; }

  // Concrete value under `b`; nullopt if unknown or a symbol is unbound.
  std::optional<int64_t> evaluate(const SymbolBindings &b) const;

  friend Dim operator+(const Dim &a, const Dim &b);
  friend Dim operator-(const Dim &a, const Dim &b);
  // Product: affine only if one side is constant, otherwise unknown.
  friend Dim operator*(const Dim &a, const Dim &b);
  // Exact division by a constant; unknown if not exactly divisible.
  Dim divExact(int64_t d) const;
  bool operator==(const Dim &o) const;
  bool operator!=(const Dim &o) const { return !(*this == o); }

  std::string str() const;

 private:
  bool unknown_ = false;
  int64_t constant_ = 0;
  std::map<std::string, int64_t> terms_;  // symbol -> non-zero coefficient
};

struct TensorType {
  DType dtype = DType::F32;
  bool ranked = true;
  std::vector<Dim> dims;

  TensorType() = default;
  TensorType(DType t, std::vector<Dim> d) : dtype(t), dims(std::move(d)) {}
  static TensorType unranked(DType t) {
    TensorType r;
    r.dtype = t;
    r.ranked = false;
    return r;
  }

  size_t rank() const { return dims.size(); }
  bool isStatic() const;                       // ranked and every dim constant
  std::optional<int64_t> numElements() const;  // when static
  bool operator==(const TensorType &o) const;
  bool operator!=(const TensorType &o) const { return !(*this == o); }
  std::string str() const;  // f32[1,text_len,128], f32[] (scalar), f32[*]
};

}  // namespace etac
