// Shape chains for the canonicalizer: the export computes position ids from
// the run-time shape, Range(0, Gather(Shape(x), i), 1). Positions(x){axis=i}
// says the same without the shape ops, so the chain dies and later passes
// (the mask and RoPE recognisers of fuse-attention) see one op.
#include "Pattern.h"
#include "Simplify.h"
#include "etac/ir/OpKinds.h"

namespace etac {

namespace {

using namespace pattern;

P intScalar(std::string name, std::function<bool(int64_t)> pred = {}) {
  return constant(std::move(name), [pred](const Tensor &t) {
    return t.numel() == 1 && t.rank() <= 1 && !isFloat(t.dtype()) && t.dtype() != DType::Bool &&
           (!pred || pred(t.getInt(0)));
  });
}

// The dim of x that n is, when n = Gather(Shape(x), i) of a Shape of the
// whole type (no start/end) at a constant index: (x, i in [0, rank)). The
// shape ops are leaves of the pattern, not part of it: other dims read them
// too, and they die once nothing does.
std::optional<std::pair<Value *, int64_t>> dimOf(const Value *n) {
  const Op *gather = n->producer;
  if (!gather || gather->kind != kind::Gather || gather->getInt("axis", 0) != 0 || !n->type.ranked ||
      n->type.rank())
    return std::nullopt;
  const Op *shape = gather->input(0)->producer;
  const Op *index = gather->input(1)->producer;
  if (!shape || shape->kind != kind::Shape || shape->hasAttr("start") || shape->hasAttr("end"))
    return std::nullopt;
  if (!index || index->kind != kind::Constant || index->getTensor("value").numel() != 1) return std::nullopt;
  Value *x = shape->input(0);
  if (!x->type.ranked) return std::nullopt;
  int64_t rank = static_cast<int64_t>(x->type.rank()), i = index->getTensor("value").getInt(0);
  if (i < -rank || i >= rank) return std::nullopt;
  return std::make_pair(x, i < 0 ? i + rank : i);
}

std::vector<Rewrite> positionsRewrites() {
  P root = op("Range", {intScalar("", [](int64_t v) { return v == 0; }), any("n"),
                        intScalar("", [](int64_t v) { return v == 1; })});
  return {{root, [](const Match &m) -> std::optional<Replacement> {
             auto dim = dimOf(m.value("n"));
             if (!dim) return std::nullopt;
             return Replacement{"Positions", {dim->first}, {{"axis", dim->second}}};
           }}};
}

}  // namespace

bool replaceShapeChains(Graph &g) {
  static const std::vector<Rewrite> rewrites = positionsRewrites();
  return applyRewrites(g, rewrites) > 0;
}

}  // namespace etac
