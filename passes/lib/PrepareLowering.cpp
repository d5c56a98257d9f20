// The passes that prepare a fused graph for lowering (etac compile runs them
// after the pipeline, so --print-after-all, --verify-each and
// --check-numerics see them like any other pass):
//   inline-blocks: Blocks are for structure; code is generated for the ops
//     they are made of.
//   decompose-fused: a fused op with a decomposition (OpDef::decompose) and no
//     kernel of its own is lowered as its parts over the same operand
//     buffers: ILSAAttention as the causal RoPE Attention kernel and the
//     runtime's anchor-row scoring (ILSAScore), so q, k and v are still
//     computed once.
//   fuse-epilogue (Fuse.cpp): an activation of a Linear's result becomes
//     the Linear's epilogue, once the blocks (whose MLPs it would hide) are
//     gone.
//   pack-qkv (PackQkv.cpp): an Attention's q, k, v Linears of one input as
//     one product, the Attention reading its column blocks.
//   fold-norm-scale (FoldNormScale.cpp): a norm's scale (and a
//     LayerNormalization's bias) moved into the weights of the products
//     that read the norm.
#include "etac/ir/OpRegistry.h"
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

class DecomposeFusedPass : public Pass {
 public:
  std::string name() const override { return "decompose-fused"; }
  std::string description() const override {
    return "Lower each fused op that has a decomposition (ILSAAttention) as its parts on the same operands";
  }
  bool run(Graph &g) override {
    std::vector<Op *> fused;
    for (const auto &op : g.ops())
      if (!decompositionOf(*op).empty()) fused.push_back(op.get());
    for (Op *op : fused) decomposeOp(g, op);
    return !fused.empty();
  }
};

}  // namespace

std::unique_ptr<Pass> createInlineBlocksPass() {
  return std::make_unique<InlineBlocksPass>();
}

std::unique_ptr<Pass> createDecomposeFusedPass() {
  return std::make_unique<DecomposeFusedPass>();
}

std::vector<std::string> loweringPipeline() {
  return {"inline-blocks", "decompose-fused", "fuse-epilogue", "pack-qkv", "fold-norm-scale"};
}

}  // namespace etac
