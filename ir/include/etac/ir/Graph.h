// The IR: a graph in SSA form. A Graph owns Values and Ops; each Op reads
// input Values (or nothing, for an absent optional input) and defines output
// Values. Ops are kept in a topological order. Op semantics are those of the
// op's definition in the registry (OpRegistry.h): the ONNX ops keep their ONNX
// names and attribute names, etac's own fused ops are defined beside them.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <variant>
#include <vector>

#include "etac/ir/Tensor.h"
#include "etac/ir/Type.h"

namespace etac {

class Op;
class Graph;

using Attribute = std::variant<int64_t, double, std::string, std::vector<int64_t>, std::vector<double>,
                               std::vector<std::string>, Tensor, DType>;

enum class AttrKind { Int, Float, String, Ints, Floats, Strings, Tensor, Type };
AttrKind attrKind(const Attribute &a);
const char *attrKindName(AttrKind k);

struct Value {
  std::string name;  // unique within the graph
  TensorType type;
  Op *producer = nullptr;  // null for graph inputs
  int resultIndex = 0;
  // Derived, never printed: what is known of the elements of a small shape-
  // like tensor (a "shape value", see OpRegistry.h), each as a Dim. Stored by
  // inferGraphTypes and the ONNX importer; nullopt = nothing known.
  std::optional<std::vector<Dim>> shapeValue;
};

class Op {
 public:
  std::string kind;             // op name in the registry: "MatMul", "Conv", ...
  std::vector<Value *> inputs;  // null = absent optional input
  std::vector<Value *> outputs;
  std::map<std::string, Attribute> attrs;
  // Nested graphs the op owns (a Block's body). Regions are isolated from
  // above: their ops read only their own graph's values, and the op passes
  // them what they need as operands (how each kind maps operands and results
  // to a region's inputs and outputs is up to its definition).
  std::vector<std::unique_ptr<Graph>> regions;

  Op();
  ~Op();  // out of line: Graph is incomplete here
  bool hasAttr(const std::string &n) const { return attrs.count(n) != 0; }
  // Typed attribute access; throw etac::Error naming the op if the attribute
  // is missing or of another kind.
  int64_t getInt(const std::string &n) const;
  int64_t getInt(const std::string &n, int64_t dflt) const;
  double getFloat(const std::string &n, double dflt) const;
  std::string getString(const std::string &n, const std::string &dflt) const;
  std::vector<int64_t> getInts(const std::string &n) const;
  std::vector<int64_t> getInts(const std::string &n, const std::vector<int64_t> &dflt) const;
  const Tensor &getTensor(const std::string &n) const;
  DType getType(const std::string &n) const;

  Value *input(size_t i) const { return i < inputs.size() ? inputs[i] : nullptr; }
  Value *output(size_t i = 0) const { return outputs.at(i); }
  // "MatMul %x" - for messages.
  std::string describe() const;
};

class Graph {
 public:
  std::string name = "main";
  std::vector<Value *> inputs;
  std::vector<Value *> outputs;
  std::map<std::string, std::string> metadata;

  Graph() = default;
  Graph(const Graph &) = delete;
  Graph &operator=(const Graph &) = delete;

  const std::vector<std::unique_ptr<Op>> &ops() const { return ops_; }

  // A new value named `hint`, made unique with a numeric suffix if taken.
  Value *newValue(const std::string &hint, TensorType type);
  Value *addInput(const std::string &name, TensorType type);
  // Creates an op and its outputs, placed just before `before` in the order
  // (at the end if null): rewrites put new ops where the ops they replace were.
  Op *addOp(const std::string &kind, std::vector<Value *> inputs, std::map<std::string, Attribute> attrs,
            const std::vector<std::pair<std::string, TensorType>> &outputs, const Op *before = nullptr);
  // Finds a value by name, or null.
  Value *findValue(const std::string &name) const;
  // Renames a value, keeping names unique; returns false if taken.
  bool rename(Value *v, const std::string &name);

  // Every use of `from` (as op input or graph output) now reads `to`. Graph
  // output names are part of the model's interface and never change: if
  // `from` is an output, `to` takes over its name (or, when `to` is itself an
  // input or output, an Identity op with that name is added).
  void replaceAllUsesWith(Value *from, Value *to);
  bool isGraphOutput(const Value *v) const;
  bool isGraphInput(const Value *v) const;
  // Removes ops whose outputs are unused and not graph outputs. Returns count.
  size_t eraseDeadOps();
  // Removes exactly these ops and their results. None of the results may
  // still be read by an op that stays or be a graph output (throws).
  void eraseOps(const std::set<const Op *> &ops);
  // Re-sorts ops topologically (stable); throws if there is a cycle.
  void topoSort();

  size_t numValues() const { return values_.size(); }

 private:
  std::vector<std::unique_ptr<Op>> ops_;
  std::vector<std::unique_ptr<Value>> values_;
  std::map<std::string, Value *> byName_;
};

// Old value -> new value, for copying ops between graphs.
using ValueMap = std::map<const Value *, Value *>;
// Copies `op` into `dst` just before `before` (at the end if null): same
// kind and attributes, operands looked up in `map` (throws if one is
// missing), regions deep-copied, results named as the originals (made unique
// in `dst`) and recorded in `map`. Tensors share their storage.
Op *cloneOp(Graph &dst, const Op &op, ValueMap &map, const Op *before = nullptr);
// A deep copy of `g`: same names, types, metadata and regions.
std::unique_ptr<Graph> cloneGraph(const Graph &g);

// Calls f(op) for every op of `g` and, after each op, of its regions,
// recursively (pre-order: an op before the ops of its bodies).
void walkOps(const Graph &g, const std::function<void(const Op &)> &f);
// The same, for rewriting ops in place (not for adding or removing ops).
void walkOpsMutable(Graph &g, const std::function<void(Op &)> &f);
// The number of ops of `g`, optionally including the ops of nested regions.
// Constants are left out when `countConstants` is false.
size_t countOps(const Graph &g, bool nested, bool countConstants = true);

// The tensor of v if a Constant op produces it, else null (also for null v):
// "the constant behind this value", for passes, codegen and tools alike.
const Tensor *constantOf(const Value *v);

// "x.1" style uniquifying of a name against a set.
std::string uniqueName(const std::string &hint, const std::map<std::string, Value *> &taken);

}  // namespace etac
