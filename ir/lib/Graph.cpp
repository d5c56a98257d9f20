#include "etac/ir/Graph.h"

#include <algorithm>
#include <set>
#include <unordered_map>

#include "etac/ir/Error.h"

namespace etac {

AttrKind attrKind(const Attribute &a) {
  return static_cast<AttrKind>(a.index());
}

const char *attrKindName(AttrKind k) {
  static const char *names[] = {"int", "float", "string", "ints", "floats", "strings", "tensor", "type"};
  return names[static_cast<int>(k)];
}

Op::Op() = default;
Op::~Op() = default;

std::string Op::describe() const {
  std::string s = kind;
  if (!outputs.empty() && outputs[0]) s += " %" + outputs[0]->name;
  return s;
}

namespace {
template <typename T>
const T &getAs(const Op &op, const std::string &n, AttrKind want) {
  auto it = op.attrs.find(n);
  if (it == op.attrs.end()) fail(op.describe(), ": missing attribute '", n, "'");
  if (attrKind(it->second) != want)
    fail(op.describe(), ": attribute '", n, "' must be ", attrKindName(want), ", got ",
         attrKindName(attrKind(it->second)));
  return std::get<T>(it->second);
}
}  // namespace

int64_t Op::getInt(const std::string &n) const {
  return getAs<int64_t>(*this, n, AttrKind::Int);
}
int64_t Op::getInt(const std::string &n, int64_t dflt) const {
  return hasAttr(n) ? getInt(n) : dflt;
}
double Op::getFloat(const std::string &n, double dflt) const {
  return hasAttr(n) ? getAs<double>(*this, n, AttrKind::Float) : dflt;
}
std::string Op::getString(const std::string &n, const std::string &dflt) const {
  return hasAttr(n) ? getAs<std::string>(*this, n, AttrKind::String) : dflt;
}
std::vector<int64_t> Op::getInts(const std::string &n) const {
  return getAs<std::vector<int64_t>>(*this, n, AttrKind::Ints);
}
std::vector<int64_t> Op::getInts(const std::string &n, const std::vector<int64_t> &dflt) const {
  return hasAttr(n) ? getInts(n) : dflt;
}
const Tensor &Op::getTensor(const std::string &n) const {
  return getAs<Tensor>(*this, n, AttrKind::Tensor);
}
DType Op::getType(const std::string &n) const {
  return getAs<DType>(*this, n, AttrKind::Type);
}

std::string uniqueName(const std::string &hint, const std::map<std::string, Value *> &taken) {
  std::string base = hint.empty() ? "v" : hint;
  if (!taken.count(base)) return base;
  for (size_t i = 1;; ++i) {
    std::string cand = base + "_" + std::to_string(i);
    if (!taken.count(cand)) return cand;
  }
}

Value *Graph::newValue(const std::string &hint, TensorType type) {
  auto v = std::make_unique<Value>();
  v->name = uniqueName(hint, byName_);
  v->type = std::move(type);
  byName_[v->name] = v.get();
  values_.push_back(std::move(v));
  return values_.back().get();
}

Value *Graph::addInput(const std::string &name, TensorType type) {
  check(!byName_.count(name), "duplicate graph input name '", name, "'");
  Value *v = newValue(name, std::move(type));
  inputs.push_back(v);
  return v;
}

Op *Graph::addOp(const std::string &kind, std::vector<Value *> ins, std::map<std::string, Attribute> attrs,
                 const std::vector<std::pair<std::string, TensorType>> &outs, const Op *before) {
  auto op = std::make_unique<Op>();
  op->kind = kind;
  op->inputs = std::move(ins);
  op->attrs = std::move(attrs);
  for (size_t i = 0; i < outs.size(); ++i) {
    Value *v = newValue(outs[i].first, outs[i].second);
    v->producer = op.get();
    v->resultIndex = static_cast<int>(i);
    op->outputs.push_back(v);
  }
  Op *result = op.get();
  auto pos =
      std::find_if(ops_.begin(), ops_.end(), [&](const std::unique_ptr<Op> &o) { return o.get() == before; });
  ops_.insert(pos, std::move(op));
  return result;
}

Value *Graph::findValue(const std::string &name) const {
  auto it = byName_.find(name);
  return it == byName_.end() ? nullptr : it->second;
}

bool Graph::rename(Value *v, const std::string &name) {
  if (v->name == name) return true;
  if (byName_.count(name)) return false;
  byName_.erase(v->name);
  v->name = name;
  byName_[name] = v;
  return true;
}

bool Graph::isGraphOutput(const Value *v) const {
  return std::find(outputs.begin(), outputs.end(), v) != outputs.end();
}

bool Graph::isGraphInput(const Value *v) const {
  return std::find(inputs.begin(), inputs.end(), v) != inputs.end();
}

void Graph::replaceAllUsesWith(Value *from, Value *to) {
  if (from == to) return;
  for (auto &op : ops_)
    for (auto &in : op->inputs)
      if (in == from) in = to;
  if (!isGraphOutput(from)) return;
  std::string name = from->name;
  Value *replacement = to;
  rename(from, uniqueName(name + ".replaced", byName_));
  if (isGraphOutput(to) || isGraphInput(to)) {
    replacement = addOp("Identity", {to}, {}, {{name, to->type}})->output();
  } else {
    rename(to, name);
  }
  for (auto &out : outputs)
    if (out == from) out = replacement;
}

size_t Graph::eraseDeadOps() {
  // Liveness by a worklist from the outputs, so the op order does not matter.
  std::set<const Value *> live;
  std::vector<const Value *> work(outputs.begin(), outputs.end());
  std::set<const Op *> liveOps;
  while (!work.empty()) {
    const Value *v = work.back();
    work.pop_back();
    if (!v || !live.insert(v).second || !v->producer) continue;
    if (!liveOps.insert(v->producer).second) continue;
    for (const Value *in : v->producer->inputs) work.push_back(in);
  }
  std::vector<bool> keep(ops_.size());
  for (size_t i = 0; i < ops_.size(); ++i) keep[i] = liveOps.count(ops_[i].get()) != 0;
  size_t erased = 0;
  std::vector<std::unique_ptr<Op>> kept;
  std::set<const Value *> dead;
  for (size_t i = 0; i < ops_.size(); ++i) {
    if (keep[i]) {
      kept.push_back(std::move(ops_[i]));
      continue;
    }
    ++erased;
    for (const Value *v : ops_[i]->outputs) dead.insert(v);
  }
  ops_ = std::move(kept);
  // Drop the dead ops' values too, so names become free again.
  std::erase_if(values_, [&](const std::unique_ptr<Value> &v) {
    if (!dead.count(v.get())) return false;
    byName_.erase(v->name);
    return true;
  });
  return erased;
}

void Graph::eraseOps(const std::set<const Op *> &doomed) {
  std::set<const Value *> dead;
  for (const auto &op : ops_)
    if (doomed.count(op.get())) dead.insert(op->outputs.begin(), op->outputs.end());
  for (const auto &op : ops_) {
    if (doomed.count(op.get())) continue;
    for (const Value *in : op->inputs)
      check(!in || !dead.count(in), "internal: erasing %", in ? in->name : "", " still read by ",
            op->describe());
  }
  for (const Value *v : outputs) check(!dead.count(v), "internal: erasing graph output %", v->name);
  std::erase_if(ops_, [&](const std::unique_ptr<Op> &op) { return doomed.count(op.get()) != 0; });
  std::erase_if(values_, [&](const std::unique_ptr<Value> &v) {
    if (!dead.count(v.get())) return false;
    byName_.erase(v->name);
    return true;
  });
}

void Graph::topoSort() {
  std::unordered_map<const Op *, size_t> index;
  for (size_t i = 0; i < ops_.size(); ++i) index[ops_[i].get()] = i;
  // Kahn's algorithm, always taking the earliest ready op to keep the order stable.
  std::vector<size_t> pending(ops_.size(), 0);
  std::vector<std::vector<size_t>> users(ops_.size());
  for (size_t i = 0; i < ops_.size(); ++i)
    for (const Value *in : ops_[i]->inputs)
      if (in && in->producer) {
        auto it = index.find(in->producer);
        check(it != index.end(), "internal: operand produced by an op outside the graph");
        users[it->second].push_back(i);
        ++pending[i];
      }
  std::set<size_t> ready;
  for (size_t i = 0; i < ops_.size(); ++i)
    if (!pending[i]) ready.insert(i);
  std::vector<std::unique_ptr<Op>> sorted;
  while (!ready.empty()) {
    size_t i = *ready.begin();
    ready.erase(ready.begin());
    for (size_t u : users[i])
      if (--pending[u] == 0) ready.insert(u);
    sorted.push_back(std::move(ops_[i]));
  }
  if (sorted.size() != ops_.size()) {
    for (size_t i = 0; i < ops_.size(); ++i)
      if (ops_[i]) fail("the graph has a cycle through ", ops_[i]->describe());
  }
  ops_ = std::move(sorted);
}

Op *cloneOp(Graph &dst, const Op &op, ValueMap &map, const Op *before) {
  std::vector<Value *> ins;
  for (const Value *in : op.inputs) {
    if (!in) {
      ins.push_back(nullptr);
      continue;
    }
    auto it = map.find(in);
    check(it != map.end(), "internal: cloning ", op.describe(), ": operand %", in->name, " has no copy");
    ins.push_back(it->second);
  }
  std::vector<std::pair<std::string, TensorType>> outs;
  for (const Value *v : op.outputs) outs.push_back({v->name, v->type});
  Op *copy = dst.addOp(op.kind, std::move(ins), op.attrs, outs, before);
  for (size_t i = 0; i < op.outputs.size(); ++i) {
    copy->outputs[i]->shapeValue = op.outputs[i]->shapeValue;
    map[op.outputs[i]] = copy->outputs[i];
  }
  for (const auto &r : op.regions) copy->regions.push_back(cloneGraph(*r));
  return copy;
}

std::unique_ptr<Graph> cloneGraph(const Graph &g) {
  auto copy = std::make_unique<Graph>();
  copy->name = g.name;
  copy->metadata = g.metadata;
  ValueMap map;
  for (const Value *v : g.inputs) {
    Value *in = copy->addInput(v->name, v->type);
    in->shapeValue = v->shapeValue;
    map[v] = in;
  }
  for (const auto &op : g.ops()) cloneOp(*copy, *op, map);
  for (const Value *v : g.outputs) copy->outputs.push_back(map.at(v));
  return copy;
}

void walkOps(const Graph &g, const std::function<void(const Op &)> &f) {
  for (const auto &op : g.ops()) {
    f(*op);
    for (const auto &r : op->regions) walkOps(*r, f);
  }
}

void walkOpsMutable(Graph &g, const std::function<void(Op &)> &f) {
  for (const auto &op : g.ops()) {
    f(*op);
    for (const auto &r : op->regions) walkOpsMutable(*r, f);
  }
}

size_t countOps(const Graph &g, bool nested, bool countConstants) {
  size_t n = 0;
  for (const auto &op : g.ops()) {
    n += countConstants || op->kind != "Constant";
    if (nested)
      for (const auto &r : op->regions) n += countOps(*r, nested, countConstants);
  }
  return n;
}

const Tensor *constantOf(const Value *v) {
  return v && v->producer && v->producer->kind == "Constant" && v->resultIndex == 0
             ? &v->producer->getTensor("value")
             : nullptr;
}

}  // namespace etac
