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

// Shape values. Exporters compute shapes at run time (Shape -> Gather ->
// Unsqueeze -> Concat -> Reshape, Range(0, Gather(Shape(x), 1), 1), ...). To
// type such graphs statically, an i64, i32 or bool tensor of rank 0 or 1 with
// at most kMaxShapeValueElements elements may carry a *shape value*: its
// elements as Dims (constants, affine expressions in the symbols, or unknown;
// bools as 0/1). It is derived information, like the types: the type
// functions of the ops that make such tensors compute it (Shape, Gather,
// Concat, Add, ...), those that take shapes, sizes or bounds read it (Reshape,
// Expand, Range, Slice, ...). Reasoning on them takes every symbol to be at
// least 1 and a symbolic shape entry to be a positive dim, as the slicing
// rules do (ops/Tensor.cpp); a run that breaks this fails the evaluator's type
// checks. It is stored on Values (Value::shapeValue) and never printed: the
// text format holds what it determines, the types.
using ShapeValue = std::vector<Dim>;
constexpr int64_t kMaxShapeValueElements = 16;
// Whether a tensor of type `t` can carry a shape value (see above).
bool carriesShapeValue(const TensorType &t);
// The shape value of a concrete tensor: its elements, if it can carry one.
std::optional<ShapeValue> shapeValueOf(const Tensor &t);

// What a type function sees: the op, its operand types, the values of
// operands that are compile-time constants, and the shape values of operands.
// An op with regions (a Block) reaches them through `op.regions`; its type
// function infers them from `inputTypes` with inferRegion() rather than
// trusting the types recorded inside, so refined operand types flow through.
// Results are written to `results` and, for results that carry one, their
// shape values with setResultValue().
struct InferContext {
  const Op &op;
  std::vector<std::optional<TensorType>> inputTypes;  // nullopt = absent
  std::vector<const Tensor *> constInputs;            // null = not constant
  std::vector<TensorType> results;
  std::vector<const ShapeValue *> inputValues = {};          // null = none known
  std::vector<std::optional<ShapeValue>> resultValues = {};  // index = result

  size_t numInputs() const { return inputTypes.size(); }
  bool has(size_t i) const { return i < inputTypes.size() && inputTypes[i].has_value(); }
  const TensorType &in(size_t i) const;  // throws if absent
  const Tensor *constant(size_t i) const { return i < constInputs.size() ? constInputs[i] : nullptr; }
  // What is known of operand i's elements: all of them for a constant
  // integer or bool tensor of rank 0 or 1 (of any length), else its shape
  // value from `inputValues`; nullopt when nothing is known.
  std::optional<ShapeValue> shapeValue(size_t i) const;
  // Sets result i's shape value (one Dim per element of its type); ignored if
  // the result cannot carry one, and constants its element type cannot hold
  // (an i32 that would wrap, a bool other than 0/1) become unknown.
  void setResultValue(size_t i, ShapeValue v);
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

// What inferring an op gives: a type per result, and the shape values of
// those results that carry one (nullopt for the others).
struct InferredOp {
  std::vector<TensorType> types;
  std::vector<std::optional<ShapeValue>> values;
};
// Where inferOp reads the shape values of operands: null = none known.
using ShapeValueOf = std::function<const ShapeValue *(const Value &)>;

// Where inferOp reads the types of operands: null = Value::type.
using TypeOf = std::function<const TensorType &(const Value &)>;

// Checks counts and attributes of `op` against its definition and runs its
// type function; returns the inferred result types and shape values. Operand
// shape values come from `valueOf` when given, else from the operands'
// Value::shapeValue; operand types from `typeOf` when given, else
// Value::type. Throws etac::Error.
InferredOp inferOp(const Op &op, const ShapeValueOf &valueOf = nullptr, const TypeOf &typeOf = nullptr);
// What the outputs of region `body` would be were its inputs of `inputTypes`
// (with shape values `inputValues`, null = none known; may be shorter): every
// op re-inferred in order, the types recorded in the region left unchanged.
// Throws etac::Error naming the failing op.
InferredOp inferRegion(const Graph &body, const std::vector<TensorType> &inputTypes,
                       const std::vector<const ShapeValue *> &inputValues = {});
// Just the types of inferOp(op).
std::vector<TensorType> inferOpTypes(const Op &op);

// Op families: each lib/ops/<Family>.cpp defines register<Family>Ops(), and
// lib/ops/Families.def lists the families. OpRegistry::get() registers them
// all on first use, so no static-initialiser tricks are needed.
#define ETAC_OP_FAMILY(F) void register##F##Ops(OpRegistry &r);
#include "etac/ir/Families.def"
#undef ETAC_OP_FAMILY

}  // namespace etac
