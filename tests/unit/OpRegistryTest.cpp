// What the registry says an op is (OpRegistry.h): traits, costs and
// attribute defaults, asked through the op rather than through lists of
// kinds; the worked example of docs/adding-an-op.md (Shrink) included.
#include <gtest/gtest.h>

#include <algorithm>

#include "OpTestUtil.h"
#include "etac/ir/OpKinds.h"
#include "etac/passes/CostModel.h"

using namespace etac;
using namespace etac::test;

namespace {

// A graph with one op of `kind` on f32 inputs of the given static shapes,
// its results typed.
struct OneOp {
  Graph g;
  Op *op = nullptr;
  OneOp(const std::string &kind, const std::vector<std::vector<Dim>> &shapes, Attrs attrs = {},
        size_t results = 1) {
    std::vector<Value *> ins;
    for (size_t i = 0; i < shapes.size(); ++i)
      ins.push_back(g.addInput("x" + std::to_string(i), TensorType(DType::F32, shapes[i])));
    std::vector<std::pair<std::string, TensorType>> outs(results, {"r", TensorType::unranked(DType::F32)});
    op = g.addOp(kind, ins, std::move(attrs), outs);
    std::vector<TensorType> types = inferOpTypes(*op);
    for (size_t i = 0; i < results; ++i) op->output(i)->type = types.at(i);
  }
};

OpCost costOf(const Op &op) {
  OpCost c;
  EXPECT_TRUE(opCost(op, {}, c)) << op.kind << " has no cost";
  return c;
}

}  // namespace

TEST(OpRegistry, TraitsComeFromTheDefinitions) {
  OneOp id("Identity", {{2, 3}});
  EXPECT_TRUE(opHas(*id.op, kView));
  EXPECT_TRUE(opHas(*id.op, kNoArithmetic));
  const OpRegistry &r = OpRegistry::get();
  for (const char *k : {"Reshape", "Squeeze", "Unsqueeze", "Flatten", "Identity"})
    EXPECT_TRUE(r.find(k)->has(kView)) << k;
  for (const char *k : {"Transpose", "Gather", "Cast", "Concat"}) {
    EXPECT_TRUE(r.find(k)->has(kNoArithmetic)) << k;
    EXPECT_FALSE(r.find(k)->has(kView)) << k;
  }
  for (const char *k : {"Add", "Shrink", "Where", "GELU"}) EXPECT_TRUE(r.find(k)->has(kElementwise)) << k;
  EXPECT_FALSE(r.find("MatMul")->has(kElementwise));
  EXPECT_TRUE(r.find("Shape")->has(kShapeOnly));
  EXPECT_TRUE(r.find("Block")->has(kHasRegions));
  EXPECT_FALSE(r.find("Softmax")->has(kHasRegions));
}

TEST(OpRegistry, CostsComeFromTheDefinitions) {
  OneOp shrink("Shrink", {{4, 5}});
  EXPECT_EQ(costOf(*shrink.op).flops, 20);  // one per element, the family's rule
  OneOp mm("MatMul", {{2, 3, 4}, {4, 5}});
  EXPECT_EQ(costOf(*mm.op).flops, 2.0 * 2 * 3 * 4 * 5);
  EXPECT_EQ(costOf(*mm.op).macs, 2.0 * 3 * 4 * 5);
  OneOp t("Transpose", {{3, 4}});
  EXPECT_EQ(costOf(*t.op).flops, 0);  // kNoArithmetic: counted, as 0
  // Attention: per query head, QK^T over dk and PV over dv; under GQA v has
  // kv_heads heads (4 query heads of dk 16 reading 2 kv heads of dv 12).
  // Packed q, k, v cost the same.
  Attrs gqa = {{"heads", int64_t{4}}, {"kv_heads", int64_t{2}}, {"scale", 0.25}};
  OneOp attn("Attention", {{1, 8, 64}, {1, 8, 32}, {1, 8, 24}}, gqa);
  EXPECT_EQ(costOf(*attn.op).macs, 1.0 * 4 * 8 * (8 * 16 + 8 * 12));
  gqa["packed"] = std::vector<int64_t>{64, 32, 24};
  OneOp packed("Attention", {{1, 8, 120}}, gqa);
  EXPECT_EQ(costOf(*packed.op).macs, costOf(*attn.op).macs);
  EXPECT_EQ(costOf(*packed.op).flops, costOf(*attn.op).flops);
  OneOp top("NonZero", {{8}});  // no rule: uncounted, never guessed
  OpCost c;
  EXPECT_FALSE(opCost(*top.op, {}, c));
}

TEST(OpRegistry, AttributeDefaultsAreWrittenOnce) {
  OneOp plain("Shrink", {{3}});
  EXPECT_EQ(attrFloat(*plain.op, "lambd"), 0.5);
  EXPECT_EQ(attrFloat(*plain.op, "bias"), 0.0);
  OneOp set("Shrink", {{3}}, {{"lambd", 1.5}});
  EXPECT_EQ(attrFloat(*set.op, "lambd"), 1.5);
  EXPECT_THROW(attrFloat(*plain.op, "no_such_attribute"), Error);
  // The evaluator reads the same defaults: Shrink(x) with lambd 0.5, bias 0.
  Tensor x = f32s({5}, {-2.f, -0.5f, 0.f, 0.25f, 3.f});
  EXPECT_EQ(values(runOne("Shrink", {&x})), (Floats{-2.f, 0.f, 0.f, 0.f, 3.f}));
  EXPECT_EQ(values(runOne("Shrink", {&x}, {{"lambd", 1.0}, {"bias", 0.5}})),
            (Floats{-1.5f, 0.f, 0.f, 0.f, 2.5f}));
}

TEST(OpRegistry, AnUnknownKindIsAnError) {
  EXPECT_THROW(OpRegistry::get().at("Sofmtax"), Error);
  EXPECT_THROW(OpRegistry::get().describe("Sofmtax", kElementwise), Error);
}

// etac/ir/OpKinds.def and the registry agree both ways, so kind::X exists
// exactly for the kinds an op definition registers.
TEST(OpRegistry, CheckedKindNamesMatchTheDefinitions) {
  std::vector<std::string> listed;
#define ETAC_OP_KIND(K) listed.push_back(#K);
#include "etac/ir/OpKinds.def"
#undef ETAC_OP_KIND
  std::sort(listed.begin(), listed.end());
  EXPECT_EQ(listed, OpRegistry::get().names());
  EXPECT_EQ(kind::Softmax, "Softmax");
}
