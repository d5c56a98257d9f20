// Unit tests of regions and the Block op: outlining and inlining
// (etac/ir/Outline.h), the Block type function with symbolic dims, the
// verifier's checks of bodies, the textual format and the evaluator through
// blocks, and the passes that must leave blocks valid.
#include <gtest/gtest.h>

#include "etac/eval/Evaluator.h"
#include "etac/ir/Error.h"
#include "etac/ir/OpRegistry.h"
#include "etac/ir/Outline.h"
#include "etac/ir/Parser.h"
#include "etac/ir/Printer.h"
#include "etac/ir/Verifier.h"
#include "etac/passes/Pass.h"

using namespace etac;

namespace {

// A stand-in for a layer: %x, %pos in, a residual chain %a..%d, read after
// the layer by %e (and %d returned), %x also read outside.
const char *kLayer = R"(graph @layer(%x: f32[1,text_len,4], %pos: f32[1,text_len,4]) {
  %w = Constant() {value = dense<f32[4]: 0.5, -1.0, 2.0, 0.25>} : f32[4]
  %a = Add(%x, %pos) : f32[1,text_len,4]
  %b = Mul(%a, %w) : f32[1,text_len,4]
  %c = Tanh(%b) : f32[1,text_len,4]
  %d = Add(%c, %a) : f32[1,text_len,4]
  %e = Mul(%d, %w) : f32[1,text_len,4]
  %f = Concat(%e, %x) {axis = 1} : f32[1,2*text_len,4]
  return %f, %d
}
)";

const Op *opNamed(const Graph &g, const std::string &result) {
  const Value *v = g.findValue(result);
  return v ? v->producer : nullptr;
}

std::map<std::string, Tensor> run(const Graph &g, uint64_t seed = 1) {
  return evaluateGraph(g, randomInputs(g, {{"text_len", 5}}, seed));
}

void expectSameOutputs(const std::map<std::string, Tensor> &a, const std::map<std::string, Tensor> &b) {
  ASSERT_EQ(a.size(), b.size());
  for (const auto &[name, t] : a) {
    ASSERT_TRUE(b.count(name)) << name;
    EXPECT_TRUE(t.bitwiseEqual(b.at(name))) << name;
  }
}

Op *outlineLayer(Graph &g) {
  std::vector<Op *> ops = opsBetween(g, {g.findValue("x"), g.findValue("pos")}, {g.findValue("d")});
  return outlineBlock(g, ops, "llm.layer", 3);
}

}  // namespace

TEST(Outline, OpsBetweenStopsAtEntriesAndConstants) {
  auto g = parseGraph(kLayer);
  std::vector<Op *> ops = opsBetween(*g, {g->findValue("a")}, {g->findValue("d")});
  ASSERT_EQ(ops.size(), 3u);  // b, c, d: not a (an entry), not w (a constant)
  EXPECT_EQ(ops[0], opNamed(*g, "b"));
  EXPECT_EQ(ops[2], opNamed(*g, "d"));
}

TEST(Outline, BlockComputesWhatTheOpsDid) {
  auto g = parseGraph(kLayer);
  auto before = run(*g);
  Op *b = outlineLayer(*g);
  verifyOrThrow(*g);
  EXPECT_EQ(b->kind, "Block");
  EXPECT_EQ(b->getString("block", ""), "llm.layer");
  EXPECT_EQ(b->getInt("index"), 3);
  // Operands in order of first use; the one result keeps its name and is
  // still the graph output.
  ASSERT_EQ(b->inputs.size(), 2u);
  EXPECT_EQ(b->inputs[0]->name, "x");
  EXPECT_EQ(b->inputs[1]->name, "pos");
  ASSERT_EQ(b->outputs.size(), 1u);
  EXPECT_EQ(b->output()->name, "d");
  EXPECT_EQ(g->outputs[1], b->output());
  // The body: the inputs, a copy of the constant, the four ops.
  const Graph &body = *b->regions.at(0);
  EXPECT_EQ(body.inputs.size(), 2u);
  EXPECT_EQ(countOps(body, false), 5u);
  EXPECT_EQ(body.outputs.at(0)->name, "d");
  // Outer: w (still read by %e), the block, e, f.
  EXPECT_EQ(countOps(*g, false), 4u);
  EXPECT_EQ(countOps(*g, true), 9u);
  EXPECT_EQ(countOps(*g, true, /*countConstants=*/false), 7u);
  expectSameOutputs(before, run(*g));

  // Inlining gives back the same computation and the same names.
  inlineBlock(*g, b);
  verifyOrThrow(*g);
  g->eraseDeadOps();
  expectSameOutputs(before, run(*g));
  EXPECT_NE(g->findValue("d"), nullptr);
  EXPECT_EQ(g->outputs[1]->name, "d");
  EXPECT_EQ(countOps(*g, true), countOps(*g, false));
}

TEST(Outline, ResultsReadOutsideAndGraphOutputs) {
  auto g = parseGraph(kLayer);
  auto before = run(*g);
  // %a is read by %d inside and, once %d stays outside, outside too.
  Op *b = outlineBlock(*g,
                       {const_cast<Op *>(opNamed(*g, "a")), const_cast<Op *>(opNamed(*g, "b")),
                        const_cast<Op *>(opNamed(*g, "c"))},
                       "x.part", 0);
  verifyOrThrow(*g);
  ASSERT_EQ(b->outputs.size(), 2u);  // a (read by d), c (read by d)
  EXPECT_EQ(b->outputs[0]->name, "a");
  EXPECT_EQ(b->outputs[1]->name, "c");
  expectSameOutputs(before, run(*g));
  // A block whose result is a graph output directly: %e and %f.
  Op *tail =
      outlineBlock(*g, {const_cast<Op *>(opNamed(*g, "e")), const_cast<Op *>(opNamed(*g, "f"))}, "x.tail", 1);
  verifyOrThrow(*g);
  EXPECT_EQ(g->outputs[0], tail->outputs.back());
  EXPECT_EQ(g->outputs[0]->name, "f");
  expectSameOutputs(before, run(*g));
  // Inlining both in turn.
  inlineBlock(*g, tail);
  inlineBlock(*g, b);
  verifyOrThrow(*g);
  EXPECT_EQ(g->outputs[0]->name, "f");
  expectSameOutputs(before, run(*g));
}

TEST(Outline, NonConvexSetIsRejected) {
  auto g = parseGraph(kLayer);
  std::string text = printGraph(*g);
  // a -> b -> c -> d: {a, d} without b, c leaves the set and comes back.
  try {
    outlineBlock(*g, {const_cast<Op *>(opNamed(*g, "a")), const_cast<Op *>(opNamed(*g, "d"))}, "bad", 0);
    FAIL() << "expected an error";
  } catch (const Error &e) {
    EXPECT_NE(std::string(e.what()).find("not convex"), std::string::npos) << e.what();
  }
  EXPECT_EQ(printGraph(*g), text);  // unchanged
  EXPECT_THROW(outlineBlock(*g, {}, "empty", 0), Error);
  EXPECT_THROW(outlineBlock(*g, {const_cast<Op *>(opNamed(*g, "w"))}, "constants only", 0), Error);
}

TEST(Outline, NestedBlocksAndWalk) {
  auto g = parseGraph(kLayer);
  auto before = run(*g);
  Op *outer = outlineLayer(*g);
  Graph &body = *outer->regions[0];
  outlineBlock(body, {const_cast<Op *>(opNamed(body, "b")), const_cast<Op *>(opNamed(body, "c"))}, "mlp", 0);
  verifyOrThrow(*g);
  size_t blocks = 0;
  walkOps(*g, [&](const Op &op) { blocks += op.kind == "Block"; });
  EXPECT_EQ(blocks, 2u);
  expectSameOutputs(before, run(*g));
  // The text format round-trips nested bodies exactly.
  std::string printed = printGraph(*g);
  auto reparsed = parseGraph(printed);
  verifyOrThrow(*reparsed);
  EXPECT_EQ(printGraph(*reparsed), printed);
  expectSameOutputs(before, run(*reparsed));
}

TEST(Block, SymbolicDimsFlowThroughTheBody) {
  auto g = parseGraph(kLayer);
  Op *b = outlineLayer(*g);
  EXPECT_EQ(inferOpTypes(*b).at(0).str(), "f32[1,text_len,4]");
  // A refined input type reaches the body and comes back out.
  g->inputs[0]->type = TensorType(DType::F32, {Dim(1), Dim::symbol("n") + Dim(96), Dim(4)});
  g->inputs[1]->type = g->inputs[0]->type;
  inferGraphTypes(*g);
  verifyOrThrow(*g);
  EXPECT_EQ(b->output()->type.str(), "f32[1,n+96,4]");
  EXPECT_EQ(b->regions[0]->inputs[0]->type.str(), "f32[1,n+96,4]");
  EXPECT_EQ(g->findValue("f")->type.str(), "f32[1,2*n+192,4]");
}

TEST(Block, VerifierChecksTheBody) {
  auto g = parseGraph(kLayer);
  Op *b = outlineLayer(*g);
  Graph &body = *b->regions[0];
  // Every problem found, one per line.
  auto problems = [&] {
    std::string all;
    for (const std::string &p : verifyGraph(*g)) all += p + "\n";
    return all;
  };
  ASSERT_EQ(problems(), "");

  // A body op reading an outer value breaks isolation.
  Op *inner = const_cast<Op *>(opNamed(body, "a"));
  Value *saved = inner->inputs[1];
  inner->inputs[1] = g->inputs[1];
  EXPECT_NE(problems().find("in body of Block %d: Add %a: operand 1 (%pos) is defined outside its body"),
            std::string::npos)
      << problems();
  inner->inputs[1] = saved;

  // Operands and body inputs must match in number and type.
  b->inputs.pop_back();
  EXPECT_NE(problems().find("has 1 operands but its body has 2 inputs"), std::string::npos) << problems();
  b->inputs.push_back(g->findValue("e"));
  EXPECT_NE(problems().find("not defined before its use"), std::string::npos) << problems();
  b->inputs.back() = g->inputs[1];
  body.inputs[1]->type = TensorType(DType::F32, {Dim(1), Dim::symbol("text_len"), Dim(5)});
  EXPECT_NE(
      problems().find("operand 1 has type f32[1,text_len,4] but body input %pos has type f32[1,text_len,5]"),
      std::string::npos)
      << problems();
}

TEST(Block, PrintingElidesConstantsInBodies) {
  auto g = parseGraph(kLayer);
  outlineLayer(*g);
  PrintOptions opts;
  opts.elideTensorsAbove = 2;
  std::string text = printGraph(*g, opts);
  EXPECT_NE(text.find("    %w = Constant() {value = dense<f32[4]: ...>} : f32[4]"), std::string::npos)
      << text;
  EXPECT_NE(text.find("  %d = Block(%x, %pos) {block = \"llm.layer\", index = 3} : f32[1,text_len,4] {\n"
                      "    inputs(%x: f32[1,text_len,4], %pos: f32[1,text_len,4])\n"),
            std::string::npos)
      << text;
}

TEST(Block, ParserRejectsOuterValuesInBodies) {
  const char *text = R"(graph @g(%x: f32[2], %y: f32[2]) {
  %z = Block(%x) {block = "b", index = 0} : f32[2] {
    inputs(%x: f32[2])
    %o = Add(%x, %y) : f32[2]
    return %o
  }
  return %z
}
)";
  try {
    parseGraph(text, "t.etair");
    FAIL() << "expected an error";
  } catch (const Error &e) {
    EXPECT_NE(std::string(e.what()).find("t.etair:4:19: %y is defined outside this body"), std::string::npos)
        << e.what();
  }
}

TEST(Block, PassesKeepBlocksValid) {
  auto g = parseGraph(kLayer);
  auto before = run(*g);
  outlineLayer(*g);
  // Two identical blocks on the same operands: CSE must not merge them
  // (it does not look into bodies), canonicalize must keep both valid.
  Op *first = nullptr;
  for (const auto &op : g->ops())
    if (op->kind == "Block") first = op.get();
  ValueMap map;
  for (const Value *v : g->inputs) map[v] = const_cast<Value *>(v);
  Op *copy = cloneOp(*g, *first, map);
  g->outputs.push_back(copy->output());
  verifyOrThrow(*g);
  PassRegistry::get().create("cse")->run(*g);
  size_t blocks = 0;
  walkOps(*g, [&](const Op &op) { blocks += op.kind == "Block"; });
  EXPECT_EQ(blocks, 2u);
  PassRegistry::get().create("canonicalize")->run(*g);
  verifyOrThrow(*g);
  auto after = run(*g);
  for (const auto &[name, t] : before) EXPECT_TRUE(t.bitwiseEqual(after.at(name))) << name;

  // A block of constants folds away.
  auto c = parseGraph(R"(graph @c(%x: f32[2]) {
  %k = Constant() {value = dense<f32[2]: 1.0, 2.0>} : f32[2]
  %z = Block(%k) {block = "b", index = 0} : f32[2] {
    inputs(%k: f32[2])
    %o = Add(%k, %k) : f32[2]
    return %o
  }
  %r = Add(%x, %z) : f32[2]
  return %r
}
)");
  verifyOrThrow(*c);
  PassRegistry::get().create("canonicalize")->run(*c);
  verifyOrThrow(*c);
  EXPECT_EQ(countOps(*c, true), 2u);  // the folded constant and the Add
}
