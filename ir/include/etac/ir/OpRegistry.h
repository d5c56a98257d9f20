// Op definitions. Each op kind is defined once (OpDef): its operand and result
// counts, its attributes (kind, required or default), a type function that
// both verifies the op and computes its result types from the operand types
// (with dims symbolic), its traits, its cost, and, for a fused op, the ops it
// is made of. Verification and shape inference share the function so they
// can never disagree; passes, the evaluator and codegen ask the definition
// rather than keeping lists of kinds.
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
  // The value of an optional attribute that is not set (ONNX's default),
  // read through attrFloat/attrInt below: written here once, not at each use.
  std::optional<Attribute> dflt = std::nullopt;
};

// What an op is beyond its types, for the passes, the cost model and codegen
// to ask instead of keeping lists of kinds (OpDef::traits).
enum OpTrait : unsigned {
  // Result element i depends on element i of each (broadcast) operand only.
  kElementwise = 1u << 0,
  // Result 0 is operand 0's elements unchanged in row-major order, under a
  // new shape (Reshape, Squeeze, ...): codegen aliases it, no copy.
  kView = 1u << 1,
  // Moves, selects, converts or makes data, with no arithmetic to count:
  // the cost model gives it 0 FLOPs (Transpose, Gather, Cast, Shape, ...).
  kNoArithmetic = 1u << 2,
  // Reads only its operands' shapes, never their elements (Shape, Size).
  kShapeOnly = 1u << 3,
  // Has nested graphs (regions) that passes must look into (Block).
  kHasRegions = 1u << 4,
};

// The cost of one op at concrete shapes (`etac analyze`'s conventions are in
// etac/passes/CostModel.h): FLOPs, with a multiply-add 2, and the
// multiply-adds of matrix products alone.
struct OpCost {
  double flops = 0;
  double macs = 0;
};
// The operand shapes (empty for absent operands) and result shapes a cost
// function sees.
struct CostShapes {
  std::vector<std::vector<int64_t>> in, out;
  bool has(size_t i) const { return i < in.size() && !in[i].empty(); }
};
using CostFn = std::function<OpCost(const Op &, const CostShapes &)>;
// Common cost functions: `flops` per element of result 0, or of operand 0.
CostFn perResultElement(double flops);
CostFn perOperandElement(double flops);
double numel(const std::vector<int64_t> &shape);

// A fused op defined as the ops it fuses, each over the fused op's own
// operands: result i of the fused op is the result of part i. The type
// function (inferDecomposed), the evaluator (when no kernel of its own is
// registered) and lowering (the decompose-fused pass) all read it, so the
// fused op's meaning is written once.
struct OpPart {
  std::string kind;
  std::vector<int> operands;  // indices into the fused op's operands; -1: absent
  std::map<std::string, Attribute> attrs;
};
using DecomposeFn = std::function<std::vector<OpPart>(const Op &)>;

struct OpDef {
  std::string name;
  int minInputs = 0, maxInputs = 0;    // maxInputs -1: variadic
  int minOutputs = 1, maxOutputs = 1;  // maxOutputs -1: variadic
  std::vector<AttrSpec> attrs;
  TypeFn inferTypes;
  std::string summary;              // one line, for `etac ops`
  unsigned traits = 0;              // OpTrait bits
  CostFn cost = nullptr;            // empty: the cost model does not know it (never guessed)
  DecomposeFn decompose = nullptr;  // a fused op: the ops it is made of (OpPart)

  bool has(OpTrait t) const { return (traits & t) != 0; }
};

class OpRegistry {
 public:
  static OpRegistry &get();
  void add(OpDef def);
  const OpDef *find(const std::string &name) const;
  // The definition of a kind that must exist: an unknown one is an internal
  // error (a misspelt kind in a family file fails at the first use).
  OpDef &at(const std::string &name);
  std::vector<std::string> names() const;
  // A family gives its ops traits and costs next to their definitions.
  void describe(const std::string &name, unsigned traits, CostFn cost = nullptr);

 private:
  std::map<std::string, OpDef> defs_;
};

// Whether op's kind has trait t (false for a kind with no definition).
bool opHas(const Op &op, OpTrait t);

// Attribute `name` of `op`, or the default its definition gives; one that is
// neither set nor defaulted is an internal error (the spec is missing one).
double attrFloat(const Op &op, const std::string &name);
int64_t attrInt(const Op &op, const std::string &name);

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

// The type function of a fused op with a decomposition: each part's result
// type, as the part's own type function infers it from the fused op's
// operands (errors say which part failed).
void inferDecomposed(InferContext &c);
// The parts of `op` (OpDef::decompose), or empty if its kind has none.
std::vector<OpPart> decompositionOf(const Op &op);
// Replaces `op`, which has a decomposition, by its parts in `g` (inserted
// where op was, each result keeping the name of op's result it replaces).
void decomposeOp(Graph &g, Op *op);

// Op families: each lib/ops/<Family>.cpp defines register<Family>Ops(), and
// lib/ops/Families.def lists the families. OpRegistry::get() registers them
// all on first use, so no static-initialiser tricks are needed.
#define ETAC_OP_FAMILY(F) void register##F##Ops(OpRegistry &r);
#include "etac/ir/Families.def"
#undef ETAC_OP_FAMILY

}  // namespace etac
