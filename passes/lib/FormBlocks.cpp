// form-blocks: outlines the model's building blocks into Block ops
// (ir/lib/ops/Structure.cpp), recognised by the structure of their fused ops
// (after fuse-attention), never by names:
//   llm.layer      h1 = h + Linear(Attention(Linear(n)x3)), n = RMSNorm(h);
//                  out = h1 + SwiGLU(RMSNorm(h1))                (LLaMA, pre-norm)
//   vit.block      the same with LayerNorm and a GELU MLP      (pre-LN ViT block)
//   tfm            Div(ReduceSum(Mul(B(...B(x + E)), w)), s): the time embedding
//                  add, the temporal pre-LN blocks (tfm.block) and the
//                  normalised time-weighted sum (paper eq. 1-2)
//   decoder.layer  x2 = LN(x1 + Linear(Attention(q, Linear(mem)x2))),
//                  out = LN(x2 + Linear(GELU(Linear(x2)))), with the self-attention
//                  sublayer x1 = LN(x0 + Linear(Attention(Linear(x0)x3))) when it is
//                  not constant (the first decoder layer's reads only the learned
//                  queries and is folded), and q = Linear(x1) or a folded constant.
// Blocks of one kind are numbered from 1 in graph order. Preserves the
// graph's values and names; the ops move into block bodies.
#include <map>

#include "Pattern.h"
#include "etac/ir/Outline.h"
#include "etac/passes/Pass.h"

namespace etac {

namespace {

using namespace pattern;

// Linear(x, W) or Linear(x, W, b).
P linear(const P &x) { return oneOf({op("Linear", {x, any()}), op("Linear", {x, any(), any()})}); }

// Attention over projections of q-side and kv-side values, with or without
// mask and RoPE operands (trailing absent operands are not stored).
P attention(const P &q, const P &kv) {
  P k = linear(kv), v = linear(kv);
  return oneOf({op("Attention", {q, k, v}), op("Attention", {q, k, v, any()}),
                op("Attention", {q, k, v, optional(any()), any(), any()})});
}

P layerNorm(const P &x, std::string name = "") {
  return oneOf({op("LayerNormalization", {x, any(), any()}, name), op("LayerNormalization", {x, any()}, name)});
}

P llmLayer() {
  P h = any("h");
  P n = op("RMSNorm", {h, any()}, "n1");
  P h1 = op("Add", {h, linear(attention(linear(n), n))}, "h1");
  return op("Add", {h1, op("SwiGLU", {op("RMSNorm", {h1, any()}), any(), any(), any()})});
}

P preLnBlock() {
  P x = any("x");
  P n = layerNorm(x, "n1");
  P h1 = op("Add", {x, linear(attention(linear(n), n))}, "h1");
  return op("Add", {h1, linear(op("GELU", {linear(layerNorm(h1))}))});
}

P decoderLayer() {
  P x0 = any("x0");
  P selfAttn = layerNorm(op("Add", {x0, linear(attention(linear(x0), x0))}), "x1");
  P x1 = oneOf({selfAttn, any("x1")});
  P q = oneOf({linear(x1), constant("")});
  P x2 = layerNorm(op("Add", {x1, linear(attention(q, any("mem")))}), "x2");
  return layerNorm(op("Add", {x2, linear(op("GELU", {linear(x2)}))}));
}

bool isBlock(const Op *o, const std::string &kind) {
  return o && o->kind == "Block" && o->getString("block", "") == kind;
}

// Outlines the first match of `pattern` (from the end of the graph); false if
// none.
bool outlineFirst(Graph &g, const P &pattern, const std::string &kind) {
  Uses uses(g);
  for (auto it = g.ops().rbegin(); it != g.ops().rend(); ++it) {
    std::optional<Match> m = match(pattern, it->get(), g, uses);
    if (!m) continue;
    std::vector<Op *> ops;
    for (const auto &o : g.ops())
      if (m->tree.count(o.get())) ops.push_back(o.get());
    outlineBlock(g, ops, kind, 0);
    return true;
  }
  return false;
}

// The TFM around already outlined pre-LN blocks: Div(ReduceSum(Mul(y, w), axes), s)
// with y the end of a chain of blocks that starts at Add(x, E).
bool outlineTfm(Graph &g) {
  P y = any("y", [](const Value &v) { return isBlock(v.producer, "prenorm.block"); });
  P pattern = op("Div", {op("ReduceSum", {op("Mul", {y, constant("w")}), constant("axes")}), constant("s")});
  Uses uses(g);
  for (auto it = g.ops().rbegin(); it != g.ops().rend(); ++it) {
    std::optional<Match> m = match(pattern, it->get(), g, uses);
    if (!m) continue;
    std::vector<Op *> chain;
    Value *v = m->value("y");
    while (isBlock(v->producer, "prenorm.block") && v->producer->inputs.size() == 1 &&
           uses.users[v].size() == 1) {
      chain.insert(chain.begin(), v->producer);
      v = v->producer->input(0);
    }
    Op *add = v->producer;
    bool embedded = add && add->kind == "Add" && add->input(1) && add->input(1)->producer &&
                    add->input(1)->producer->kind == "Constant" && uses.users[v].size() == 1;
    if (chain.empty() || !embedded) continue;
    for (Op *b : chain) b->attrs["block"] = std::string("tfm.block");
    std::vector<Op *> ops{add};
    ops.insert(ops.end(), chain.begin(), chain.end());
    for (const auto &o : g.ops())
      if (m->tree.count(o.get())) ops.push_back(o.get());
    outlineBlock(g, ops, "tfm", 0);
    return true;
  }
  return false;
}

class FormBlocksPass : public Pass {
 public:
  std::string name() const override { return "form-blocks"; }
  std::string description() const override {
    return "Outline ViT blocks, the TFM, LLM decoder layers and action-decoder layers into Block ops";
  }
  std::vector<std::string> needs() const override { return {"attention-fused"}; }
  std::vector<std::string> establishes() const override { return {"blocks-formed"}; }
  bool run(Graph &g) override {
    bool changed = false;
    while (outlineFirst(g, llmLayer(), "llm.layer")) changed = true;
    while (outlineFirst(g, decoderLayer(), "decoder.layer")) changed = true;
    while (outlineFirst(g, preLnBlock(), "prenorm.block")) changed = true;
    while (outlineTfm(g)) changed = true;
    // Pre-LN blocks outside the TFM are the ViT's; then number every kind.
    std::map<std::string, int64_t> count;
    for (const auto &o : g.ops()) {
      if (o->kind != "Block") continue;
      if (isBlock(o.get(), "prenorm.block")) o->attrs["block"] = std::string("vit.block");
      o->attrs["index"] = ++count[o->getString("block", "")];
      if (isBlock(o.get(), "tfm")) {
        int64_t inner = 0;
        for (const auto &b : o->regions.at(0)->ops())
          if (b->kind == "Block") b->attrs["index"] = ++inner;
      }
    }
    if (changed) g.eraseDeadOps();  // the outer copies of constants moved into bodies
    return changed;
  }
};

}  // namespace

std::unique_ptr<Pass> createFormBlocksPass() { return std::make_unique<FormBlocksPass>(); }

}  // namespace etac
