// Unit tests of the IR core: symbolic dims, types, graph editing, the
// verifier, and the printer/parser round trip.
#include <gtest/gtest.h>

#include "etac/ir/Error.h"
#include "etac/ir/OpRegistry.h"
#include "etac/ir/Parser.h"
#include "etac/ir/Printer.h"
#include "etac/ir/Verifier.h"

using namespace etac;

TEST(Dim, AffineArithmetic) {
  Dim t = Dim::symbol("text_len");
  EXPECT_EQ((t + Dim(96)).str(), "text_len+96");
  EXPECT_EQ((t + Dim(96) - Dim(100)).str(), "text_len-4");
  EXPECT_EQ((Dim(2) * t).str(), "2*text_len");
  EXPECT_EQ((t * Dim(4)).divExact(2).str(), "2*text_len");
  EXPECT_TRUE(t.divExact(2).isUnknown());
  EXPECT_TRUE((t * t).isUnknown());
  EXPECT_TRUE((t - t).isConstant());
  EXPECT_EQ((t - t).value(), 0);
  EXPECT_EQ((t + Dim(3)).evaluate({{"text_len", 5}}).value(), 8);
  EXPECT_FALSE((t + Dim(3)).evaluate({}).has_value());
  EXPECT_EQ(t.asSymbol().value(), "text_len");
  EXPECT_FALSE((t + Dim(1)).asSymbol().has_value());
}

TEST(Type, Printing) {
  EXPECT_EQ(TensorType(DType::F32, {Dim(1), Dim::symbol("n") + Dim(2), Dim::unknown()}).str(),
            "f32[1,n+2,?]");
  EXPECT_EQ(TensorType(DType::I64, {}).str(), "i64[]");
  EXPECT_EQ(TensorType::unranked(DType::Bool).str(), "bool[*]");
}

namespace {
const char *kSample = R"(graph @sample(%x: f32[1,text_len,4], %"odd name": i64[2]) {
  meta "etac.note" = "quote \" and \\ and \x01"
  %w = Constant() {value = dense<f32[4]: 0.5, -1.0, 3.0e+38, 1.0e-45>} : f32[4]
  %big = Constant() {value = dense<i64[70]: 0x)"
                      "0100000000000000"
                      "@REST@"
                      R"(>} : i64[70]
  %y = Add(%x, %w) : f32[1,text_len,4]
  %a, %b = Split(%y, _) {axis = 2, num_outputs = 2, names = ["p", "q"], f = [1.5, 2.0], e = ints[]} : f32[1,text_len,2], f32[1,text_len,2]
  return %a, %"odd name"
}
)";
std::string sampleText() {
  std::string rest;
  for (int i = 1; i < 70; ++i) rest += "0000000000000000";
  std::string text = kSample;
  text.replace(text.find("@REST@"), 6, rest);
  return text;
}
}  // namespace

TEST(PrinterParser, RoundTripIsExact) {
  std::string text = sampleText();
  auto g = parseGraph(text, "sample.etair");
  std::string printed = printGraph(*g);
  auto g2 = parseGraph(printed, "printed.etair");
  EXPECT_EQ(printGraph(*g2), printed);
  // The parsed graph keeps what was written.
  EXPECT_EQ(g->metadata.at("etac.note"), "quote \" and \\ and \x01");
  EXPECT_EQ(g->inputs[1]->name, "odd name");
  const Tensor &w = g->ops()[0]->getTensor("value");
  EXPECT_EQ(w.data<float>()[2], 3.0e38f);
  EXPECT_EQ(w.data<float>()[3], 1.0e-45f);  // a denormal survives
  EXPECT_EQ(g->ops()[1]->getTensor("value").data<int64_t>()[0], 1);
  const Op &split = *g->ops()[3];
  EXPECT_EQ(split.input(1), nullptr);
  EXPECT_EQ(std::get<std::vector<double>>(split.attrs.at("f"))[0], 1.5);
  EXPECT_TRUE(std::get<std::vector<int64_t>>(split.attrs.at("e")).empty());
}

TEST(PrinterParser, FloatsRoundTripBitExactly) {
  Graph g;
  std::vector<float> vals = {0.1f, 1.0f / 3.0f, -0.0f, 16777217.0f, 1e-40f, 65504.0f};
  Tensor t = Tensor::fromVector<float>(DType::F32, {6}, vals);
  Op *c = g.addOp("Constant", {},
                  {
                      {"value", t},
                  },
                  {{"c", t.type()}});
  g.outputs.push_back(c->output());
  auto g2 = parseGraph(printGraph(g));
  EXPECT_TRUE(g2->ops()[0]->getTensor("value").bitwiseEqual(t));
}

TEST(Parser, ReportsLineAndColumn) {
  try {
    parseGraph("graph @g(%x: f32[2]) {\n  %y = Add(%x, %nope) : f32[2]\n  return %y\n}\n", "bad.etair");
    FAIL() << "expected an error";
  } catch (const Error &e) {
    EXPECT_NE(std::string(e.what()).find("bad.etair:2:"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("undefined value %nope"), std::string::npos) << e.what();
  }
  EXPECT_THROW(parseGraph("graph @g(%x: q7[2]) {\n return %x\n}"), Error);
  EXPECT_THROW(
      parseGraph(
          "graph @g(%x: f32[2]) {\n  %c = Constant() {value = dense<f32[2]: ...>} : f32[2]\n  return %c\n}"),
      Error);
  EXPECT_THROW(parseGraph("graph @g(%x: f32[2]) {\n  %x = Neg(%x) : f32[2]\n  return %x\n}"), Error);
}

TEST(Verifier, CatchesWrongTypesAndUnknownOps) {
  auto g = parseGraph("graph @g(%x: f32[2,3]) {\n  %y = Add(%x, %x) : f32[2,4]\n  return %y\n}");
  auto problems = verifyGraph(*g);
  ASSERT_EQ(problems.size(), 1u);
  EXPECT_NE(problems[0].find("has type f32[2,4] but the op gives f32[2,3]"), std::string::npos)
      << problems[0];

  auto g2 = parseGraph("graph @g(%x: f32[2]) {\n  %y = NoSuchOp(%x) : f32[2]\n  return %y\n}");
  problems = verifyGraph(*g2);
  ASSERT_EQ(problems.size(), 1u);
  EXPECT_NE(problems[0].find("unknown op 'NoSuchOp'"), std::string::npos);
}

TEST(Graph, ReplaceUsesAndEraseDeadOps) {
  auto g = parseGraph(
      "graph @g(%x: f32[2]) {\n  %a = Neg(%x) : f32[2]\n  %b = Abs(%a) : f32[2]\n  %c = Abs(%x) : f32[2]\n"
      "  return %b\n}");
  Value *c = g->findValue("c");
  g->replaceAllUsesWith(g->findValue("b"), c);
  // Graph outputs keep their names: %c now answers to "b".
  EXPECT_EQ(g->outputs[0], c);
  EXPECT_EQ(c->name, "b");
  EXPECT_EQ(g->eraseDeadOps(), 2u);
  EXPECT_EQ(g->ops().size(), 1u);
  EXPECT_EQ(g->findValue("a"), nullptr);
  verifyOrThrow(*g);
  // Replacing an output by a graph input needs an Identity to keep the name.
  g->replaceAllUsesWith(c, g->inputs[0]);
  ASSERT_EQ(g->outputs[0]->name, "b");
  EXPECT_EQ(g->outputs[0]->producer->kind, "Identity");
  EXPECT_EQ(g->outputs[0]->producer->input(0), g->inputs[0]);
}

TEST(Graph, TopoSortDetectsCycles) {
  Graph g;
  Value *x = g.addInput("x", TensorType(DType::F32, {Dim(2)}));
  Op *a = g.addOp("Neg", {x}, {}, {{"a", x->type}});
  Op *b = g.addOp("Neg", {a->output()}, {}, {{"b", x->type}});
  a->inputs[0] = b->output();  // a <- b <- a
  g.outputs.push_back(b->output());
  EXPECT_THROW(g.topoSort(), Error);
}
