// Symbolic shape values: small integer tensors whose elements are known as
// Dims flow through the shape computations that exporters emit (Shape ->
// Gather -> Unsqueeze -> Concat -> Reshape, Range over a gathered dim,
// ConstantOfShape, Expand, Slice with computed ends, arithmetic, Equal/Where),
// so that the tensors they shape get static or symbolic types. The expected
// types are worked out by hand from the ONNX semantics of each op.
#include <gtest/gtest.h>

#include "OpTestUtil.h"
#include "etac/eval/Evaluator.h"
#include "etac/ir/Error.h"
#include "etac/ir/OpRegistry.h"
#include "etac/ir/Parser.h"
#include "etac/ir/Printer.h"
#include "etac/ir/Verifier.h"

using namespace etac;
using namespace etac::test;

namespace {

// Parses a graph (its recorded types are placeholders: `*`) and infers it.
std::unique_ptr<Graph> infer(const std::string &text) {
  std::unique_ptr<Graph> g = parseGraph(text, "test.etair");
  inferGraphTypes(*g);
  return g;
}

std::string type(const Graph &g, const std::string &name) {
  const Value *v = g.findValue(name);
  return v ? v->type.str() : "(no value %" + name + ")";
}

// "[1,text_len,?]", or "none" when nothing is known.
std::string value(const Graph &g, const std::string &name) {
  const Value *v = g.findValue(name);
  if (!v) return "(no value %" + name + ")";
  if (!v->shapeValue) return "none";
  std::string s = "[";
  for (size_t i = 0; i < v->shapeValue->size(); ++i) s += (i ? "," : "") + (*v->shapeValue)[i].str();
  return s + "]";
}

}  // namespace

// The reshape of attention heads in a torch export: the sequence length is
// read back from the tensor and the target shape assembled at run time.
// Shape(x) = [1, L, 128]; Gather(·, 1) = L; Unsqueeze -> [L];
// Concat([1], [L], [4], [32]) = [1, L, 4, 32].
TEST(ShapeValue, ShapeGatherUnsqueezeConcatReshape) {
  auto g = infer(R"(graph @g(%x: f32[1,text_len,128]) {
  %s = Shape(%x) : i64[*]
  %one = Constant() {value = dense<i64[]: 1>} : i64[]
  %n = Gather(%s, %one) {axis = 0} : i64[*]
  %axes = Constant() {value = dense<i64[1]: 0>} : i64[1]
  %n1 = Unsqueeze(%n, %axes) : i64[*]
  %b = Constant() {value = dense<i64[1]: 1>} : i64[1]
  %h = Constant() {value = dense<i64[2]: 4, 32>} : i64[2]
  %shape = Concat(%b, %n1, %h) {axis = 0} : i64[*]
  %y = Reshape(%x, %shape) : f32[*]
  %m1 = Constant() {value = dense<i64[1]: -1>} : i64[1]
  %back = Concat(%b, %n1, %m1) {axis = 0} : i64[*]
  %z = Reshape(%y, %back) : f32[*]
  %keep = Constant() {value = dense<i64[3]: 0, 0, -1>} : i64[3]
  %w = Reshape(%y, %keep) : f32[*]
  return %z, %w
}
)");
  EXPECT_EQ(value(*g, "s"), "[1,text_len,128]");
  EXPECT_EQ(type(*g, "n"), "i64[]");
  EXPECT_EQ(value(*g, "n"), "[text_len]");
  EXPECT_EQ(value(*g, "n1"), "[text_len]");
  EXPECT_EQ(value(*g, "shape"), "[1,text_len,4,32]");
  EXPECT_EQ(type(*g, "y"), "f32[1,text_len,4,32]");
  // [1, L, -1] of 1*L*4*32 elements: the -1 is 128.
  EXPECT_EQ(value(*g, "back"), "[1,text_len,-1]");
  EXPECT_EQ(type(*g, "z"), "f32[1,text_len,128]");
  // [0, 0, -1]: copies 1 and L, the rest is 4*32.
  EXPECT_EQ(type(*g, "w"), "f32[1,text_len,128]");
  EXPECT_TRUE(verifyGraph(*g).empty());
}

// RoPE positions: Range(0, Gather(Shape(x), 1), 1) has limit - start = L+96
// elements.
TEST(ShapeValue, RangeOverGatheredDim) {
  auto g = infer(R"(graph @g(%x: f32[1,text_len+96,128]) {
  %s = Shape(%x) : i64[*]
  %one = Constant() {value = dense<i64[]: 1>} : i64[]
  %n = Gather(%s, %one) {axis = 0} : i64[*]
  %start = Constant() {value = dense<i64[]: 0>} : i64[]
  %delta = Constant() {value = dense<i64[]: 1>} : i64[]
  %pos = Range(%start, %n, %delta) : i64[*]
  %two = Constant() {value = dense<i64[]: 2>} : i64[]
  %even = Range(%start, %n, %two) : i64[*]
  %three = Constant() {value = dense<i64[]: 3>} : i64[]
  %odd = Range(%three, %n, %delta) : i64[*]
  %empty = Range(%n, %start, %delta) : i64[*]
  return %pos, %even, %odd, %empty
}
)");
  EXPECT_EQ(type(*g, "pos"), "i64[text_len+96]");
  // ceil((L+96)/2) is not affine in L.
  EXPECT_EQ(type(*g, "even"), "i64[?]");
  // From 3 to L+96: L+93 elements.
  EXPECT_EQ(type(*g, "odd"), "i64[text_len+93]");
  // From L+96 up to 0: max(ceil(-(L+96)), 0) = 0.
  EXPECT_EQ(type(*g, "empty"), "i64[0]");
}

// A short range with constant bounds is itself a value: [1, 2] + [1, 1].
TEST(ShapeValue, ConstantRangeAndArithmetic) {
  auto g = infer(R"(graph @g(%x: f32[6]) {
  %a = Constant() {value = dense<i64[]: 1>} : i64[]
  %b = Constant() {value = dense<i64[]: 3>} : i64[]
  %r = Range(%a, %b, %a) : i64[*]
  %ones = Constant() {value = dense<i64[2]: 1, 1>} : i64[2]
  %shape = Add(%r, %ones) : i64[*]
  %y = Reshape(%x, %shape) : f32[*]
  return %y
}
)");
  EXPECT_EQ(value(*g, "r"), "[1,2]");
  EXPECT_EQ(value(*g, "shape"), "[2,3]");
  EXPECT_EQ(type(*g, "y"), "f32[2,3]");
}

// The causal mask: ConstantOfShape(Concat(Unsqueeze(Gather(Shape(m), 0)),
// Unsqueeze(Gather(Shape(m), 1)))) of an [n, n] tensor is [n, n].
TEST(ShapeValue, ConstantOfShapeOfGatheredDims) {
  auto g = infer(R"(graph @g(%m: bool[n,n]) {
  %s0 = Shape(%m) : i64[*]
  %s1 = Shape(%m) : i64[*]
  %i0 = Constant() {value = dense<i64[]: 0>} : i64[]
  %i1 = Constant() {value = dense<i64[]: 1>} : i64[]
  %d0 = Gather(%s0, %i0) {axis = 0} : i64[*]
  %d1 = Gather(%s1, %i1) {axis = 0} : i64[*]
  %axes = Constant() {value = dense<i64[1]: 0>} : i64[1]
  %u0 = Unsqueeze(%d0, %axes) : i64[*]
  %u1 = Unsqueeze(%d1, %axes) : i64[*]
  %shape = Concat(%u0, %u1) {axis = 0} : i64[*]
  %zeros = ConstantOfShape(%shape) {value = dense<f32[1]: 0.0>} : f32[*]
  %fill = ConstantOfShape(%u0) {value = dense<i64[1]: 7>} : i64[*]
  return %zeros, %fill
}
)");
  EXPECT_EQ(type(*g, "zeros"), "f32[n,n]");
  // An i64[n] fill carries no value: its length is not static.
  EXPECT_EQ(type(*g, "fill"), "i64[n]");
  EXPECT_EQ(value(*g, "fill"), "none");
}

// Div on shape values: exact only. L / 2 has no affine value, so the dim it
// sets stays unknown, and so does the -1 next to it; 2*L / 2 is L, and the -1
// is then 2*L*128 / L = 256.
TEST(ShapeValue, DivOnlyWhenExact) {
  auto g = infer(R"(graph @g(%x: f32[1,text_len,128], %y: f32[1,2*text_len,128]) {
  %one = Constant() {value = dense<i64[]: 1>} : i64[]
  %two = Constant() {value = dense<i64[]: 2>} : i64[]
  %axes = Constant() {value = dense<i64[1]: 0>} : i64[1]
  %b = Constant() {value = dense<i64[1]: 1>} : i64[1]
  %m1 = Constant() {value = dense<i64[1]: -1>} : i64[1]
  %sx = Shape(%x) : i64[*]
  %nx = Gather(%sx, %one) {axis = 0} : i64[*]
  %hx = Div(%nx, %two) : i64[*]
  %ux = Unsqueeze(%hx, %axes) : i64[*]
  %shx = Concat(%b, %ux, %m1) {axis = 0} : i64[*]
  %rx = Reshape(%x, %shx) : f32[*]
  %sy = Shape(%y) : i64[*]
  %ny = Gather(%sy, %one) {axis = 0} : i64[*]
  %hy = Div(%ny, %two) : i64[*]
  %uy = Unsqueeze(%hy, %axes) : i64[*]
  %shy = Concat(%b, %uy, %m1) {axis = 0} : i64[*]
  %ry = Reshape(%y, %shy) : f32[*]
  %seven = Constant() {value = dense<i64[]: -7>} : i64[]
  %q = Div(%seven, %two) : i64[*]
  return %rx, %ry, %q
}
)");
  EXPECT_EQ(value(*g, "hx"), "none");
  EXPECT_EQ(value(*g, "shx"), "[1,?,-1]");
  EXPECT_EQ(type(*g, "rx"), "f32[1,?,?]");
  EXPECT_EQ(value(*g, "hy"), "[text_len]");
  EXPECT_EQ(type(*g, "ry"), "f32[1,text_len,256]");
  // Integer Div truncates toward zero: -7 / 2 = -3.
  EXPECT_EQ(value(*g, "q"), "[-3]");
}

// Mul stays affine only with a constant factor; Sub and Neg are affine.
TEST(ShapeValue, MulSubNeg) {
  auto g = infer(R"(graph @g(%x: f32[a,b]) {
  %s = Shape(%x) : i64[*]
  %k = Constant() {value = dense<i64[2]: 3, 2>} : i64[2]
  %m = Mul(%s, %k) : i64[*]
  %sq = Mul(%s, %s) : i64[*]
  %d = Sub(%s, %k) : i64[*]
  %n = Neg(%s) : i64[*]
  return %m, %sq, %d, %n
}
)");
  EXPECT_EQ(value(*g, "m"), "[3*a,2*b]");
  EXPECT_EQ(value(*g, "sq"), "none");
  EXPECT_EQ(value(*g, "d"), "[a-3,b-2]");
  EXPECT_EQ(value(*g, "n"), "[-a,-b]");
}

// Slice with ends computed from another tensor's length (text_len), and
// with a negative symbolic start -L counting from the end of L+96.
TEST(ShapeValue, SliceWithComputedBounds) {
  auto g = infer(R"(graph @g(%h: f32[1,text_len+96,128], %ids: i64[1,text_len]) {
  %s = Shape(%ids) : i64[*]
  %one = Constant() {value = dense<i64[]: 1>} : i64[]
  %n = Gather(%s, %one) {axis = 0} : i64[*]
  %axes0 = Constant() {value = dense<i64[1]: 0>} : i64[1]
  %ends = Unsqueeze(%n, %axes0) : i64[*]
  %starts = Constant() {value = dense<i64[1]: 0>} : i64[1]
  %axes = Constant() {value = dense<i64[1]: 1>} : i64[1]
  %head = Slice(%h, %starts, %ends, %axes) : f32[*]
  %neg = Neg(%ends) : i64[*]
  %big = Constant() {value = dense<i64[1]: 9223372036854775807>} : i64[1]
  %tail = Slice(%h, %neg, %big, %axes) : f32[*]
  %sh = Shape(%h) : i64[*]
  %last2 = Slice(%sh, %axes, %big) : i64[*]
  return %head, %tail, %last2
}
)");
  EXPECT_EQ(type(*g, "head"), "f32[1,text_len,128]");
  // Start -L on a dim of L+96 is position 96; to the end: L elements.
  EXPECT_EQ(type(*g, "tail"), "f32[1,text_len,128]");
  // Elements [1:] of [1, L+96, 128].
  EXPECT_EQ(value(*g, "last2"), "[text_len+96,128]");
}

// Expand's target built at run time, with the Where(Equal(shape, -1), 1,
// shape) guard torch emits: [1, L] == -1 is provably false for both entries
// (L >= 1), so the target is [1, L].
TEST(ShapeValue, ExpandWithEqualWhere) {
  auto g = infer(R"(graph @g(%x: f32[1,1], %ids: i64[1,text_len]) {
  %shape = Shape(%ids) : i64[*]
  %m1 = Constant() {value = dense<i64[2]: -1, -1>} : i64[2]
  %eq = Equal(%shape, %m1) : bool[*]
  %ones = Constant() {value = dense<i64[2]: 1, 1>} : i64[2]
  %target = Where(%eq, %ones, %shape) : i64[*]
  %y = Expand(%x, %target) : f32[*]
  %same = Equal(%shape, %shape) : bool[*]
  return %y, %same
}
)");
  EXPECT_EQ(value(*g, "eq"), "[0,0]");
  EXPECT_EQ(value(*g, "target"), "[1,text_len]");
  EXPECT_EQ(type(*g, "y"), "f32[1,text_len]");
  EXPECT_EQ(value(*g, "same"), "[1,1]");
}

// A target entry that is not known (here from a graph input) must be 1 or
// the input dim: where the input dim is a constant other than 1, that is the
// result dim; where it is 1, the result dim is the unknown entry.
TEST(ShapeValue, ExpandWithUnknownEntry) {
  auto g = infer(R"(graph @g(%x: f32[3,1], %u: i64[1]) {
  %five = Constant() {value = dense<i64[1]: 5>} : i64[1]
  %t1 = Concat(%u, %five) {axis = 0} : i64[*]
  %y = Expand(%x, %t1) : f32[*]
  %ones = Constant() {value = dense<i64[1]: 1>} : i64[1]
  %t3 = Concat(%ones, %u) {axis = 0} : i64[*]
  %w = Expand(%x, %t3) : f32[*]
  return %y, %w
}
)");
  EXPECT_EQ(value(*g, "t1"), "[?,5]");
  EXPECT_EQ(type(*g, "y"), "f32[3,5]");
  EXPECT_EQ(type(*g, "w"), "f32[3,?]");
  // [5, ?] against [3, 1]: 5 vs 3 cannot broadcast.
  EXPECT_THROW(inferGraphTypes(*parseGraph(R"(graph @g(%x: f32[3,1], %u: i64[1]) {
  %five = Constant() {value = dense<i64[1]: 5>} : i64[1]
  %t2 = Concat(%five, %u) {axis = 0} : i64[*]
  %z = Expand(%x, %t2) : f32[*]
  return %z
}
)")),
               Error);
}

// Max/Min decide where the order is provable (symbols are at least 1),
// Cast to an integer type keeps the value, Cast to float drops it.
TEST(ShapeValue, MaxMinCast) {
  auto g = infer(R"(graph @g(%x: f32[1,text_len,8]) {
  %s = Shape(%x) : i64[*]
  %one = Constant() {value = dense<i64[]: 1>} : i64[]
  %n = Gather(%s, %one) {axis = 0} : i64[*]
  %c96 = Constant() {value = dense<i64[]: 96>} : i64[]
  %n96 = Add(%n, %c96) : i64[*]
  %mx = Max(%n, %one) : i64[*]
  %mn = Min(%n96, %c96) : i64[*]
  %c5 = Constant() {value = dense<i64[]: 5>} : i64[]
  %open = Max(%n, %c5) : i64[*]
  %i32 = Cast(%s) {to = i32} : i32[*]
  %f = Cast(%s) {to = f32} : f32[*]
  %back = Cast(%f) {to = i64} : i64[*]
  %y = Reshape(%x, %i32) : f32[*]
  %z = Reshape(%x, %back) : f32[*]
  return %mx, %mn, %open, %y, %z
}
)");
  EXPECT_EQ(value(*g, "mx"), "[text_len]");
  EXPECT_EQ(value(*g, "mn"), "[96]");
  EXPECT_EQ(value(*g, "open"), "none");  // L may be below or above 5
  EXPECT_EQ(value(*g, "i32"), "[1,text_len,8]");
  EXPECT_EQ(value(*g, "f"), "none");
  EXPECT_EQ(value(*g, "back"), "none");
  EXPECT_EQ(type(*g, "y"), "f32[1,text_len,8]");
  EXPECT_EQ(type(*g, "z"), "f32[?,?,?]");
}

// Split sizes and TopK's K from shape values; with one size unknown it is
// what the others leave of the dim.
TEST(ShapeValue, SplitAndTopK) {
  auto g = infer(R"(graph @g(%x: f32[1,text_len+4,8], %ids: i64[1,text_len], %u: i64[1]) {
  %s = Shape(%ids) : i64[*]
  %b = Constant() {value = dense<i64[1]: 1>} : i64[1]
  %n = Slice(%s, %b, %b) : i64[*]
  %e = Constant() {value = dense<i64[1]: 2>} : i64[1]
  %len = Slice(%s, %b, %e) : i64[*]
  %four = Constant() {value = dense<i64[1]: 4>} : i64[1]
  %sizes = Concat(%four, %len) {axis = 0} : i64[*]
  %p, %q = Split(%x, %sizes) {axis = 1} : f32[*], f32[*]
  %sizes2 = Concat(%four, %u) {axis = 0} : i64[*]
  %p2, %q2 = Split(%x, %sizes2) {axis = 1} : f32[*], f32[*]
  %v, %i = TopK(%x, %len) {axis = 1} : f32[*], i64[*]
  return %p, %q, %p2, %q2, %v, %i, %n
}
)");
  EXPECT_EQ(value(*g, "n"), "none");  // [1:1] is empty: nothing to know
  EXPECT_EQ(type(*g, "n"), "i64[0]");
  EXPECT_EQ(value(*g, "sizes"), "[4,text_len]");
  EXPECT_EQ(type(*g, "p"), "f32[1,4,8]");
  EXPECT_EQ(type(*g, "q"), "f32[1,text_len,8]");
  // [4, ?]: the second size is (L+4) - 4.
  EXPECT_EQ(value(*g, "sizes2"), "[4,?]");
  EXPECT_EQ(type(*g, "p2"), "f32[1,4,8]");
  EXPECT_EQ(type(*g, "q2"), "f32[1,text_len,8]");
  EXPECT_EQ(type(*g, "v"), "f32[1,text_len,8]");
  EXPECT_EQ(type(*g, "i"), "i64[1,text_len,8]");
}

// Graph inputs never carry values, whatever their type: only ops derive them.
TEST(ShapeValue, GraphInputsCarryNothing) {
  auto g = infer(R"(graph @g(%x: f32[6], %shape: i64[2]) {
  %y = Reshape(%x, %shape) : f32[*]
  return %y
}
)");
  EXPECT_EQ(value(*g, "shape"), "none");
  EXPECT_EQ(type(*g, "y"), "f32[?,?]");
}

// Shape values are derived, not part of the text: printing a graph whose
// values carry them, parsing and re-inferring gives the same text.
TEST(ShapeValue, NotPrintedAndRoundTrips) {
  auto g = infer(R"(graph @g(%x: f32[1,text_len,128]) {
  %s = Shape(%x) : i64[*]
  %one = Constant() {value = dense<i64[]: 1>} : i64[]
  %n = Gather(%s, %one) {axis = 0} : i64[*]
  %start = Constant() {value = dense<i64[]: 0>} : i64[]
  %pos = Range(%start, %n, %one) : i64[*]
  return %pos
}
)");
  std::string text = printGraph(*g);
  EXPECT_NE(text.find("%pos = Range(%start, %n, %one) : i64[text_len]"), std::string::npos) << text;
  auto again = parseGraph(text);
  EXPECT_EQ(value(*again, "n"), "none");  // the parser does not derive them
  EXPECT_TRUE(verifyGraph(*again).empty());
  inferGraphTypes(*again);
  EXPECT_EQ(printGraph(*again), text);
}

// The verifier derives shape values itself: a recorded type that contradicts
// them is reported even though the parsed values carry none.
TEST(ShapeValue, VerifierUsesDerivedValues) {
  auto g = parseGraph(R"(graph @g(%x: f32[1,text_len,128]) {
  %s = Shape(%x) : i64[3]
  %one = Constant() {value = dense<i64[]: 1>} : i64[]
  %n = Gather(%s, %one) {axis = 0} : i64[]
  %start = Constant() {value = dense<i64[]: 0>} : i64[]
  %pos = Range(%start, %n, %one) : i64[text_len+1]
  return %pos
}
)");
  std::vector<std::string> problems = verifyGraph(*g);
  ASSERT_EQ(problems.size(), 1u);
  EXPECT_NE(problems[0].find("has type i64[text_len+1] but the op gives i64[text_len]"), std::string::npos)
      << problems[0];
}

// Soundness: the evaluator checks every computed tensor against its static
// type (binding text_len on first sight); the inferred symbolic types of the
// whole chain hold for two lengths.
TEST(ShapeValue, EvaluatorAgreesAtTwoLengths) {
  auto g = infer(R"(graph @g(%x: f32[1,text_len,128]) {
  %s = Shape(%x) : i64[*]
  %one = Constant() {value = dense<i64[]: 1>} : i64[]
  %n = Gather(%s, %one) {axis = 0} : i64[*]
  %axes = Constant() {value = dense<i64[1]: 0>} : i64[1]
  %n1 = Unsqueeze(%n, %axes) : i64[*]
  %h = Constant() {value = dense<i64[3]: 1, 4, 32>} : i64[3]
  %c1 = Constant() {value = dense<i64[1]: 1>} : i64[1]
  %c3 = Constant() {value = dense<i64[1]: 3>} : i64[1]
  %b = Slice(%h, %axes, %c1) : i64[*]
  %rest = Slice(%h, %c1, %c3) : i64[*]
  %shape = Concat(%b, %n1, %rest) {axis = 0} : i64[*]
  %y = Reshape(%x, %shape) : f32[*]
  %start = Constant() {value = dense<i64[]: 0>} : i64[]
  %pos = Range(%start, %n, %one) : i64[*]
  %u = Unsqueeze(%pos, %axes) : i64[*]
  %mask2 = Concat(%n1, %n1) {axis = 0} : i64[*]
  %zeros = ConstantOfShape(%mask2) {value = dense<f32[1]: 0.0>} : f32[*]
  return %y, %u, %zeros
}
)");
  EXPECT_EQ(type(*g, "y"), "f32[1,text_len,4,32]");
  EXPECT_EQ(type(*g, "u"), "i64[1,text_len]");
  EXPECT_EQ(type(*g, "zeros"), "f32[text_len,text_len]");
  for (int64_t len : {3, 7}) {
    auto out = evaluateGraph(*g, {{"x", zeros(DType::F32, {1, len, 128})}});
    EXPECT_EQ(out.at("y").shape(), (std::vector<int64_t>{1, len, 4, 32}));
    EXPECT_EQ(out.at("zeros").shape(), (std::vector<int64_t>{len, len}));
  }
}

// torch.arange(L, dtype=torch.float): Range(0.0, Cast(Gather(Shape(x), 1)),
// 1.0) has L elements, read through the Cast of the shape value; a step of
// 0.5 has 2L; a step of 0.3 is not counted (not affine, so unknown rather
// than wrong); from 2.0, L-2. The evaluator agrees at two lengths.
TEST(ShapeValue, FloatRangeOverCastDim) {
  auto g = infer(R"(graph @g(%x: f32[1,text_len]) {
  %s = Shape(%x) : i64[*]
  %one = Constant() {value = dense<i64[]: 1>} : i64[]
  %n = Gather(%s, %one) {axis = 0} : i64[*]
  %nf = Cast(%n) {to = f32} : f32[*]
  %zero = Constant() {value = dense<f32[]: 0.0>} : f32[]
  %two = Constant() {value = dense<f32[]: 2.0>} : f32[]
  %step = Constant() {value = dense<f32[]: 1.0>} : f32[]
  %half = Constant() {value = dense<f32[]: 0.5>} : f32[]
  %odd = Constant() {value = dense<f32[]: 0.3>} : f32[]
  %pos = Range(%zero, %nf, %step) : f32[*]
  %halves = Range(%zero, %nf, %half) : f32[*]
  %thirds = Range(%zero, %nf, %odd) : f32[*]
  %late = Range(%two, %nf, %step) : f32[*]
  return %pos, %halves, %thirds, %late
}
)");
  EXPECT_EQ(type(*g, "pos"), "f32[text_len]");
  EXPECT_EQ(type(*g, "halves"), "f32[2*text_len]");
  EXPECT_EQ(type(*g, "thirds"), "f32[?]");
  EXPECT_EQ(type(*g, "late"), "f32[text_len-2]");
  for (int64_t len : {3, 7}) {
    auto out = evaluateGraph(*g, {{"x", zeros(DType::F32, {1, len})}});
    EXPECT_EQ(out.at("pos").shape(), (std::vector<int64_t>{len}));
    EXPECT_EQ(out.at("halves").shape(), (std::vector<int64_t>{2 * len}));
    EXPECT_EQ(out.at("late").shape(), (std::vector<int64_t>{len - 2}));
    EXPECT_FLOAT_EQ(out.at("halves").getDouble(3), 1.5);
  }
}
