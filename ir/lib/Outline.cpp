#include "etac/ir/Outline.h"

#include <algorithm>
#include <set>

#include "etac/ir/Error.h"

namespace etac {

namespace {

bool isConstantOp(const Op *op) {
  return op && op->kind == "Constant";
}

}  // namespace

Op *outlineBlock(Graph &g, const std::vector<Op *> &ops, const std::string &block, int64_t index) {
  std::set<const Op *> inSet;
  for (const Op *op : ops)
    if (!isConstantOp(op)) inSet.insert(op);
  check(!inSet.empty(), "outlining '", block, "' ", index, ": no ops to outline");
  // The set in graph order; the first op is where the block goes.
  std::vector<Op *> members;
  for (const auto &op : g.ops())
    if (inSet.count(op.get())) members.push_back(op.get());
  check(members.size() == inSet.size(), "outlining '", block, "' ", index, ": an op is not in the graph");

  // Convexity, in one sweep in topological order: `reached` are the outside
  // ops that depend on the set; a member reading one of them closes a path
  // out of the set and back in.
  std::set<const Op *> reached;
  for (const auto &op : g.ops()) {
    bool member = inSet.count(op.get()) != 0, fromSet = false;
    for (const Value *in : op->inputs) {
      if (!in || !in->producer) continue;
      if (member && reached.count(in->producer))
        fail("outlining '", block, "' ", index, ": the ops are not convex: ", op->describe(), " depends on ",
             in->producer->describe(), ", outside them, which depends on them");
      fromSet |= inSet.count(in->producer) || reached.count(in->producer);
    }
    if (!member && fromSet) reached.insert(op.get());
  }

  // Operands in order of first use; results: the members' values that are
  // read outside or returned.
  std::vector<Value *> operands;
  std::set<const Value *> seenOperand;
  for (Op *op : members)
    for (Value *in : op->inputs)
      if (in && !isConstantOp(in->producer) && !inSet.count(in->producer) && seenOperand.insert(in).second)
        operands.push_back(in);
  std::set<const Value *> usedOutside(g.outputs.begin(), g.outputs.end());
  for (const auto &op : g.ops())
    if (!inSet.count(op.get()))
      for (const Value *in : op->inputs) usedOutside.insert(in);
  std::vector<Value *> results;
  for (Op *op : members)
    for (Value *v : op->outputs)
      if (usedOutside.count(v)) results.push_back(v);
  check(!results.empty(), "outlining '", block, "' ", index,
        ": nothing the ops compute is used outside them");

  // The body: inputs named as the operands, constants copied on first use,
  // the members copied in order.
  auto body = std::make_unique<Graph>();
  body->name = "body";  // not part of the IR (Printer.h)
  ValueMap map;
  for (Value *v : operands) map[v] = body->addInput(v->name, v->type);
  for (Op *op : members) {
    for (const Value *in : op->inputs)
      if (in && isConstantOp(in->producer) && !map.count(in)) cloneOp(*body, *in->producer, map);
    cloneOp(*body, *op, map);
  }
  for (Value *v : results) body->outputs.push_back(map.at(v));

  std::vector<std::pair<std::string, TensorType>> outs;
  for (Value *v : results) outs.push_back({v->name + ".outlined", v->type});
  Op *b = g.addOp("Block", operands, {{"block", block}, {"index", index}}, outs, members.front());
  b->regions.push_back(std::move(body));
  std::vector<std::string> names;
  for (Value *v : results) names.push_back(v->name);
  for (size_t i = 0; i < results.size(); ++i) {
    b->outputs[i]->shapeValue = results[i]->shapeValue;
    g.replaceAllUsesWith(results[i], b->outputs[i]);
  }
  g.eraseOps(inSet);
  // The replaced values' names are free now (a graph output's name was
  // already passed on by replaceAllUsesWith: renaming it is a no-op).
  for (size_t i = 0; i < results.size(); ++i) g.rename(b->outputs[i], names[i]);
  // Producers of operands may sit between the first member and the block's
  // place; convexity guarantees an order exists.
  g.topoSort();
  return b;
}

std::vector<Op *> inlineBlock(Graph &g, Op *block) {
  check(block && block->kind == "Block" && block->regions.size() == 1, "inlining: not a Block op");
  bool found = false;
  for (const auto &op : g.ops()) found |= op.get() == block;
  check(found, "inlining ", block->describe(), ": the op is not in the graph");
  const Graph &body = *block->regions[0];
  check(body.inputs.size() == block->inputs.size() && body.outputs.size() == block->outputs.size(),
        "inlining ", block->describe(), ": its operands or results do not match its body");
  ValueMap map;
  for (size_t i = 0; i < body.inputs.size(); ++i) map[body.inputs[i]] = block->inputs[i];
  std::vector<Op *> copies;
  for (const auto &op : body.ops()) copies.push_back(cloneOp(g, *op, map, block));
  std::set<const Value *> copied;
  for (Op *op : copies) copied.insert(op->outputs.begin(), op->outputs.end());
  std::vector<std::pair<Value *, std::string>> renames;
  for (size_t i = 0; i < body.outputs.size(); ++i) {
    Value *from = block->outputs[i], *to = map.at(body.outputs[i]);
    bool wasOutput = g.isGraphOutput(from);
    std::string n = from->name;
    g.replaceAllUsesWith(from, to);
    // A result's name passes to its replacement (for graph outputs
    // replaceAllUsesWith did it), unless that is an operand of the block or
    // replaces another result too.
    if (!wasOutput && copied.count(to)) renames.push_back({to, n});
  }
  g.eraseOps({block});
  std::set<const Value *> renamed;
  for (auto &[v, n] : renames)
    if (renamed.insert(v).second && !g.isGraphOutput(v)) g.rename(v, n);
  g.topoSort();  // replaceAllUsesWith may have appended an Identity
  return copies;
}

std::vector<Op *> opsBetween(const Graph &g, const std::vector<Value *> &entries,
                             const std::vector<Value *> &exits) {
  std::set<const Value *> stop(entries.begin(), entries.end());
  std::set<const Op *> slice;
  std::vector<const Value *> work(exits.begin(), exits.end());
  while (!work.empty()) {
    const Value *v = work.back();
    work.pop_back();
    if (!v || stop.count(v) || !v->producer || isConstantOp(v->producer)) continue;
    if (!slice.insert(v->producer).second) continue;
    for (const Value *in : v->producer->inputs) work.push_back(in);
  }
  std::vector<Op *> result;
  for (const auto &op : g.ops())
    if (slice.count(op.get())) result.push_back(op.get());
  return result;
}

}  // namespace etac
