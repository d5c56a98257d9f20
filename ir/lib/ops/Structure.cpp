// Structural ops: ops that own nested graphs (regions).
//   Block(operands...) {block, index} { body }
// A composite building block of the model - a ViT block, the TFM, an LLM
// decoder layer, an action-decoder layer - outlined into one op so that
// passes and codegen can treat it as a unit while the ops it is made of
// (Attention, RMSNorm, Linear, ...) stay visible in its body. The body is
// isolated from above: operand i is body input i, result j is body output j,
// and the body reads nothing else of the enclosing graph (its weights are
// Constant ops inside it). `block` says what it is ("vit.block", "tfm",
// "llm.layer", "decoder.layer", ...); `index` is its 1-based position among
// the blocks of that kind, in model order (the L-th llm.layer has index L,
// counting layers from 1 as the ETA-VLA paper and --ilsa layer=L do).
// Outlining and inlining: etac/ir/Outline.h.
#include <string>

#include "OpUtil.h"
#include "etac/ir/Error.h"
#include "etac/ir/Verifier.h"

namespace etac {

namespace {

using namespace ops;

void inferBlock(InferContext &c) {
  if (c.op.regions.size() != 1)
    c.error("expects 1 region (the body), got " + str(static_cast<int64_t>(c.op.regions.size())));
  const Graph &body = *c.op.regions[0];
  if (body.inputs.size() != c.numInputs())
    c.error("has " + str(static_cast<int64_t>(c.numInputs())) + " operands but its body has " +
            str(static_cast<int64_t>(body.inputs.size())) + " inputs");
  if (body.outputs.size() != c.op.outputs.size())
    c.error("has " + str(static_cast<int64_t>(c.op.outputs.size())) + " results but its body returns " +
            str(static_cast<int64_t>(body.outputs.size())) + " values");
  std::vector<TensorType> types;
  for (size_t i = 0; i < c.numInputs(); ++i) {
    if (!c.has(i))
      c.error("operand " + str(static_cast<int64_t>(i)) + " is absent; a body input needs a value");
    const Value *in = body.inputs[i];
    if (!typesCompatible(in->type, c.in(i)))
      c.error("operand " + str(static_cast<int64_t>(i)) + " has type " + c.in(i).str() + " but body input %" +
              in->name + " has type " + in->type.str());
    types.push_back(c.in(i));
  }
  // The body typed afresh from the operands: symbolic dims and shape values
  // learnt outside reach inside and come back out as the result types.
  InferredOp r;
  try {
    r = inferRegion(body, types, c.inputValues);
  } catch (const Error &e) {
    c.error(std::string("in its body: ") + e.what());
  }
  for (size_t i = 0; i < r.types.size(); ++i) {
    result(c, r.types[i]);
    if (r.values[i]) c.setResultValue(i, *r.values[i]);
  }
}

}  // namespace

void registerStructureOps(OpRegistry &r) {
  r.add({"Block",
         0,
         -1,
         1,
         -1,
         {{"block", AttrKind::String, true}, {"index", AttrKind::Int, true}},
         inferBlock,
         "a composite building block (ViT block, LLM layer, ...): its body, isolated from above"});
  r.describe("Block", kHasRegions);
}

}  // namespace etac
