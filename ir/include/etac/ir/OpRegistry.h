// Op definitions. Each op kind is defined once: its operand and result counts,
// its attributes (kind, required or default), and a type function that both
// verifies the op and computes its result types from the operand types (with
// dims symbolic). Verification and shape inference share the function so they
// can never disagree.
#pragma once

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "etac/ir/Graph.h"

namespace etac {

// What a type function sees: the op, its operand types, and the values of
// operands that are compile-time constants (for Reshape shapes, Slice starts,
// ...). Results are written to `results`.
struct InferContext {
  const Op &op;
  std::vector<std::optional<TensorType>> inputTypes;  // nullopt = absent
  std::vector<const Tensor *> constInputs;            // null = not constant
  std::vector<TensorType> results;

  size_t numInputs() const { return inputTypes.size(); }
  bool has(size_t i) const { return i < inputTypes.size() && inputTypes[i].has_value(); }
  const TensorType &in(size_t i) const;  // throws if absent
  const Tensor *constant(size_t i) const {
    return i < constInputs.size() ? constInputs[i] : nullptr;
  }
  [[noreturn]] void error(const std::string &msg) const;
};

using TypeFn = std::function<void(InferContext &)>;

struct AttrSpec {
  std::string name;
  AttrKind kind;
  bool required = false;
};

struct OpDef {
  std::string name;
  int minInputs = 0, maxInputs = 0;    // maxInputs -1: variadic
  int minOutputs = 1, maxOutputs = 1;  // maxOutputs -1: variadic
  std::vector<AttrSpec> attrs;
  TypeFn inferTypes;
  std::string summary;  // one line, for `etac ops`
};

class OpRegistry {
 public:
  static OpRegistry &get();
  void add(OpDef def);
  const OpDef *find(const std::string &name) const;
  std::vector<std::string> names() const;

 private:
  std::map<std::string, OpDef> defs_;
};

// Checks counts and attributes of `op` against its definition and runs its
// type function; returns the inferred result types. Throws etac::Error.
std::vector<TensorType> inferOpTypes(const Op &op);

// Op families: each lib/ops/<Family>.cpp defines register<Family>Ops(), and
// lib/ops/Families.def lists the families. OpRegistry::get() registers them
// all on first use, so no static-initialiser tricks are needed.
#define ETAC_OP_FAMILY(F) void register##F##Ops(OpRegistry &r);
#include "etac/ir/Families.def"
#undef ETAC_OP_FAMILY

}  // namespace etac
