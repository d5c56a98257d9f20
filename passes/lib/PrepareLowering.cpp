// The passes that prepare a fused graph for lowering (etac compile runs them
// after the pipeline, so --print-after-all, --verify-each and
// --check-numerics see them like any other pass):
//   inline-blocks: Blocks are for structure; code is generated for the ops
//     they are made of.
//   split-ilsa-attention: ILSAAttention is lowered as its two parts over the
//     same q/k/v buffers, the causal RoPE Attention kernel and the runtime's
//     anchor-row scoring (ILSAScore), so q, k and v are still computed once.
#include "etac/ir/OpKinds.h"
#include "etac/ir/Outline.h"
#include "etac/passes/Pass.h"

namespace etac {

namespace {

class InlineBlocksPass : public Pass {
 public:
  std::string name() const override { return "inline-blocks"; }
  std::string description() const override { return "Inline every Block (code is generated for its body)"; }
  bool run(Graph &g) override {
    bool changed = false;
    for (bool again = true; again;) {
      again = false;
      for (const auto &op : g.ops())
        if (!op->regions.empty()) {
          inlineBlock(g, op.get());
          again = changed = true;
          break;
        }
    }
    return changed;
  }
};

// k [1, L, G*d] with each of its G heads repeated H/G times: [1, L, H*d],
// as Slices and a Concat (the runtime's anchor scoring reads one k head per
// query head).
Value *repeatKvHeads(Graph &g, Value *k, int64_t heads, int64_t kvHeads, const Op *before) {
  int64_t d = k->type.dims[2].value() / kvHeads, group = heads / kvHeads;
  auto i64 = [&](int64_t v) {
    Tensor t = Tensor::fromVector<int64_t>(DType::I64, {1}, {v});
    return g.addOp("Constant", {}, {{"value", t}}, {{k->name + ".b", t.type()}}, before)->output();
  };
  std::vector<Value *> parts;
  for (int64_t h = 0; h < heads; ++h) {
    TensorType t = k->type;
    t.dims[2] = d;
    int64_t start = h / group * d;
    parts.push_back(
        g.addOp("Slice", {k, i64(start), i64(start + d), i64(2)}, {}, {{k->name + ".kv", t}}, before)
            ->output());
  }
  TensorType t = k->type;
  t.dims[2] = heads * d;
  return g.addOp("Concat", parts, {{"axis", int64_t(2)}}, {{k->name + ".repeated", t}}, before)->output();
}

class SplitIlsaAttentionPass : public Pass {
 public:
  std::string name() const override { return "split-ilsa-attention"; }
  std::string description() const override {
    return "Lower ILSAAttention as Attention (causal RoPE) and ILSAScore on the same q/k/v";
  }
  bool run(Graph &g) override {
    std::vector<Op *> fused;
    for (const auto &op : g.ops())
      if (op->kind == kind::ILSAAttention) fused.push_back(op.get());
    for (Op *op : fused) {
      int64_t heads = op->getInt("heads"), kvHeads = op->getInt("kv_heads", heads);
      std::map<std::string, Attribute> attrs{{"heads", heads}, {"scale", op->getFloat("scale", 0)}};
      std::map<std::string, Attribute> attn = attrs;
      attn["causal"] = int64_t(1);
      attn["kv_heads"] = kvHeads;
      attn["interleaved"] = op->getInt("interleaved", 0);
      Value *out = op->output(0), *score = op->output(1);
      std::string outName = out->name, scoreName = score->name;
      g.rename(out, outName + ".fused");
      g.rename(score, scoreName + ".fused");
      Op *a = g.addOp("Attention",
                      {op->input(0), op->input(1), op->input(2), nullptr, op->input(3), op->input(4)}, attn,
                      {{outName, out->type}}, op);
      Value *k = kvHeads == heads ? op->input(1) : repeatKvHeads(g, op->input(1), heads, kvHeads, op);
      Op *s = g.addOp("ILSAScore", {op->input(0), k, op->input(5)}, attrs, {{scoreName, score->type}}, op);
      g.replaceAllUsesWith(out, a->output());
      g.replaceAllUsesWith(score, s->output());
    }
    if (!fused.empty()) g.eraseDeadOps();
    return !fused.empty();
  }
};

}  // namespace

std::unique_ptr<Pass> createInlineBlocksPass() {
  return std::make_unique<InlineBlocksPass>();
}

std::unique_ptr<Pass> createSplitIlsaAttentionPass() {
  return std::make_unique<SplitIlsaAttentionPass>();
}

std::vector<std::string> loweringPipeline() {
  return {"inline-blocks", "split-ilsa-attention"};
}

}  // namespace etac
