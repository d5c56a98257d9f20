// insert-ilsa: inserts the Intra-LLM Sparse Aggregator (paper §III-C, the
// ILSA ops of ir/lib/ops/Ilsa.cpp) at the LLM decoder layers of --ilsa specs.
//
// With `layer=L`, the L-th llm.layer block (form-blocks; numbered from 1)
// runs on the full sequence; its attention becomes ILSAAttention, which also
// yields the RoPE-free anchor scores of the layer's input (anchors from
// ILSAAnchors on that input), or, for fastv, layer max(L-1, 1) also yields
// its ILSAProbeScore row. After the block, ILSASelect picks the kept
// positions, and the layer's output and the position ids are gathered there:
// every later layer runs on the shorter sequence, with RoPE at the surviving
// original positions and the causal mask over the new order. The shorter
// length is text_len + kept (kept = V - floor(P V) is static), and it flows
// through shape inference to the end of the graph.
//
// Where the visual tokens are comes from etac/passes/TokenLayout.h. Errors
// (no LLM layers, a layer out of range or used twice, no layout) name what
// is wrong; the pass never silently does nothing.
#include <algorithm>
#include <cstdio>
#include <map>
#include <set>

#include "Values.h"
#include "etac/ir/Error.h"
#include "etac/ir/OpKinds.h"
#include "etac/ir/PackedQkv.h"
#include "etac/ir/Verifier.h"
#include "etac/passes/IlsaSpec.h"
#include "etac/passes/Pass.h"
#include "etac/passes/TokenLayout.h"

namespace etac {

namespace {

// "layer=7,prune=0.35", for messages.
std::string specText(const IlsaSpec &s) {
  char prune[32];
  std::snprintf(prune, sizeof prune, "%g", s.prune);
  return "layer=" + std::to_string(s.layer) + ",prune=" + prune;
}

// The LLM layer's attention inside its body (Attention, or ILSAAttention if
// an earlier spec fused it), and what it reads.
struct LayerParts {
  Op *attention = nullptr;
  Value *positions = nullptr, *invFreq = nullptr;
  size_t hInput = 0, posInput = 0;  // body input indices of the layer input and positions
};

// `fused`: the layer whose attention becomes ILSAAttention (which takes no
// mask); other layers only need their stream and positions found.
LayerParts layerParts(Op &block, bool fused = true) {
  Graph &body = *block.regions.at(0);
  LayerParts p;
  auto where = [&](const std::string &what) {
    return "llm.layer " + std::to_string(block.getInt("index")) + ": " + what;
  };
  for (const auto &o : body.ops()) {
    if (o->kind == kind::Attention && (o->input(4) || o->getInt("causal", 0) == 1)) {
      if (p.attention) fail("insert-ilsa: ", where("has two causal or RoPE attentions"));
      if (fused && o->getInt("causal", 0) != 1)
        fail("insert-ilsa: ", where("its attention '" + o->output()->name +
                                    "' is not causal (causal = 0: its mask was not proved causal)"));
      if (fused && o->input(3))
        fail("insert-ilsa: ", where("its attention '" + o->output()->name + "' has a mask operand '" +
                                    o->input(3)->name + "' besides causal = 1; ILSAAttention takes none"));
      if (!o->input(4)) fail("insert-ilsa: ", where("its attention '" + o->output()->name + "' has no RoPE"));
      if (packedQkv(*o))
        fail("insert-ilsa: ", where("its attention '" + o->output()->name +
                                    "' reads packed q, k, v (pack-qkv); run insert-ilsa before pack-qkv"));
      p.attention = o.get();
      p.positions = o->input(4), p.invFreq = o->input(5);
    } else if (o->kind == kind::ILSAAttention) {
      p.attention = o.get();
      p.positions = o->input(3), p.invFreq = o->input(4);
    }
  }
  if (!p.attention) fail("insert-ilsa: ", where("has no causal RoPE Attention"));
  auto indexOf = [&](const Value *v, const std::string &what) {
    auto it = std::find(body.inputs.begin(), body.inputs.end(), v);
    if (it == body.inputs.end()) fail("insert-ilsa: ", where(what));
    return static_cast<size_t>(it - body.inputs.begin());
  };
  // The layer input (the residual stream) is the operand typed as the
  // layer's output from which the attention's q is computed.
  std::vector<size_t> stream;
  for (size_t i = 0; i < body.inputs.size(); ++i)
    if (body.inputs[i]->type == block.output(0)->type && dependsOn(p.attention->input(0), body.inputs[i]))
      stream.push_back(i);
  if (stream.size() != 1)
    fail("insert-ilsa: ",
         where("expected one operand typed as its output (" + block.output(0)->type.str() +
               ") from which the attention's q is computed, found " + std::to_string(stream.size())));
  p.hInput = stream[0];
  p.posInput = indexOf(p.positions, "its positions '" + p.positions->name +
                                        "' are computed inside the layer, not an operand of it");
  return p;
}

// The axes of `v` whose dim is the sequence length `len`.
std::vector<int64_t> sequenceAxes(const Value &v, const Dim &len) {
  std::vector<int64_t> axes;
  if (!v.type.ranked) return axes;
  for (size_t i = 0; i < v.type.rank(); ++i)
    if (v.type.dims[i] == len) axes.push_back(static_cast<int64_t>(i));
  return axes;
}

// The attributes ILSAAttention takes from the Attention it replaces.
std::map<std::string, Attribute> ilsaAttrs(const Op &a) {
  std::map<std::string, Attribute> attrs = {{"heads", a.getInt("heads")}, {"scale", a.getFloat("scale", 0)}};
  for (const char *k : {"kv_heads", "interleaved"})  // grouped-query, GPT-J RoPE (fuse-attention)
    if (a.hasAttr(k)) attrs[k] = a.getInt(k);
  return attrs;
}

// Rebuilds `block` with one more result, the body value `v`; returns it.
Value *addBlockResult(Graph &g, Op *&block, Value *v, const std::string &name) {
  Graph &body = *block->regions.at(0);
  body.outputs.push_back(v);
  std::vector<std::pair<std::string, TensorType>> outs;
  for (Value *o : block->outputs) {
    outs.push_back({o->name, o->type});
    g.rename(o, o->name + ".old");
  }
  outs.push_back({name, v->type});
  Op *nb = g.addOp("Block", block->inputs, block->attrs, outs, block);
  nb->regions = std::move(block->regions);
  for (size_t i = 0; i < block->outputs.size(); ++i) g.replaceAllUsesWith(block->outputs[i], nb->outputs[i]);
  block = nb;
  return nb->outputs.back();
}

// Whether v (a top-level value of g) is computed from x.
bool dependsOnTop(const Graph &, const Value *v, const Value *x) {
  return dependsOn(v, x);
}

// Every use of `from` in `g`'s top level, except by `keep`, reads `to`.
void replaceUsesExcept(Graph &g, Value *from, Value *to, const Op *keep) {
  for (const auto &o : g.ops())
    if (o.get() != keep)
      for (Value *&in : o->inputs)
        if (in == from) in = to;
  for (Value *&out : g.outputs)
    if (out == from) out = to;
}

class InsertIlsaPass : public Pass {
 public:
  InsertIlsaPass(std::vector<IlsaSpec> specs, bool keptOutputs)
      : specs_(std::move(specs)), keptOutputs_(keptOutputs) {}
  std::string name() const override { return "insert-ilsa"; }
  std::string description() const override {
    return "Insert ILSA token pruning at the LLM layers given by --ilsa (fused attention + scoring, gathers)";
  }
  std::vector<std::string> needs() const override { return {"blocks-formed"}; }
  bool preservesNumerics() const override { return false; }  // it prunes tokens
  bool run(Graph &g) override {
    if (specs_.empty()) fail("insert-ilsa: no --ilsa spec given");
    std::map<int64_t, Op *> layers;
    for (const auto &o : g.ops())
      if (o->kind == kind::Block && o->getString("block", "") == "llm.layer")
        layers[o->getInt("index")] = o.get();
    if (layers.empty())
      fail(
          "insert-ilsa: the graph has no LLM decoder layer (no llm.layer block: RMSNorm, causal RoPE "
          "Attention, "
          "SwiGLU); cannot place ILSA");
    std::vector<IlsaSpec> specs = specs_;
    std::sort(specs.begin(), specs.end(),
              [](const IlsaSpec &a, const IlsaSpec &b) { return a.layer < b.layer; });
    for (size_t i = 0; i < specs.size(); ++i) {
      if (!layers.count(specs[i].layer))
        fail("--ilsa ", specText(specs[i]), ": layer ", specs[i].layer, " is out of range: the model has ",
             layers.size(), " LLM decoder layers (1..", layers.size(), ")");
      if (i > 0 && specs[i].layer == specs[i - 1].layer)
        fail("--ilsa: layer ", specs[i].layer, " is given twice");
    }
    TokenLayout layout = findTokenLayout(g, *layers.begin()->second->input(0));
    std::vector<int64_t> segs = layout.attribute();
    int64_t visual = layout.visualTokens();
    std::map<int64_t, Value *> keptAt;  // layer -> kept indices into its input
    // The visual tokens at the input of layer `index`: every op that reads
    // the layout is told them, as end-relative segments resolve against the
    // original length L - visual + V (etac/ir/Ilsa.h).
    std::map<int64_t, int64_t> keptAfter;  // ILSA layer -> its visual tokens kept
    auto visualAt = [&](int64_t index) {
      int64_t v = layout.visualTokens();
      for (const auto &[l, kept] : keptAfter)
        if (l < index) v = kept;
      return v;
    };

    for (const IlsaSpec &spec : specs) {
      Op *block = layers.at(spec.layer);
      LayerParts parts = layerParts(*block);
      Value *score = nullptr;
      if (spec.strategy == "fastv") {
        int64_t probeLayer = std::max<int64_t>(spec.layer - 1, 1);
        Op *&probe = layers.at(probeLayer);
        LayerParts pp = layerParts(*probe);
        Graph &body = *probe->regions.at(0);
        Op *a = pp.attention;
        if (a->hasAttr("kv_heads") || a->getInt("interleaved", 0))
          fail("insert-ilsa: fastv scoring of grouped-query or interleaved-RoPE attention is not supported");
        Op *row = body.addOp("ILSAProbeScore", {a->input(0), a->input(1), pp.positions, pp.invFreq},
                             {{"heads", a->getInt("heads")},
                              {"scale", a->getFloat("scale", 0)},
                              {"visual_segments", segs},
                              {"visual", visualAt(probeLayer)}},
                             {{"ilsa.probe", TensorType::unranked(DType::F32)}}, a);
        score = addBlockResult(g, probe, row->output(), "ilsa_probe_layer" + std::to_string(probeLayer));
        if (probeLayer != spec.layer && keptAt.count(probeLayer))  // align the row with layer L's input
          score = g.addOp("Gather", {score, keptAt.at(probeLayer)}, {{"axis", int64_t(0)}},
                          {{score->name + ".kept", TensorType::unranked(DType::F32)}})
                      ->output();
        block = layers.at(spec.layer);
      } else if (ilsaStrategyUsesScore(spec.strategy)) {
        Graph &body = *block->regions.at(0);
        Op *a = parts.attention;
        Value *hBody = body.inputs[parts.hInput];
        if (a->kind != kind::Attention) fail("insert-ilsa: llm.layer ", spec.layer, " already has ILSA");
        Op *anchors = body.addOp("ILSAAnchors", {hBody, parts.positions},
                                 {{"visual_segments", segs}, {"visual", visual}},
                                 {{"ilsa.anchors", TensorType::unranked(DType::Bool)}}, a);
        std::string outName = a->output()->name;
        body.rename(a->output(), outName + ".unfused");
        Op *fused =
            body.addOp("ILSAAttention",
                       {a->input(0), a->input(1), a->input(2), a->input(4), a->input(5), anchors->output()},
                       ilsaAttrs(*a),
                       {{outName, a->output()->type}, {"ilsa.score", TensorType::unranked(DType::F32)}}, a);
        body.replaceAllUsesWith(a->output(), fused->output(0));
        body.eraseDeadOps();
        score = addBlockResult(g, block, fused->output(1), "ilsa_score_layer" + std::to_string(spec.layer));
        layers[spec.layer] = block;
      }
      Value *h = block->input(parts.hInput), *pos = block->input(parts.posInput), *out = block->output(0);
      std::string tag = "layer" + std::to_string(spec.layer);
      Op *select = g.addOp("ILSASelect", {score, h, pos},
                           {{"visual_segments", segs},
                            {"visual", visual},
                            {"prune", spec.prune},
                            {"recycle", spec.recycle},
                            {"strategy", spec.strategy},
                            {"seed", spec.seed}},
                           {{"ilsa_kept_" + tag, TensorType::unranked(DType::I64)}});
      Value *kept = select->output();
      Op *gh = g.addOp("Gather", {out, kept}, {{"axis", int64_t(1)}}, {{out->name + ".ilsa", out->type}});
      Op *gp = g.addOp("Gather", {pos, kept}, {{"axis", int64_t(0)}}, {{"ilsa_positions_" + tag, pos->type}});
      replaceUsesExcept(g, out, gh->output(), gh);
      // Every per-position value a later layer reads (positions, cos/sin
      // tables, masks: operands with the sequence length as a dim) is
      // gathered at the kept positions, along each such axis. Positions
      // computed from the pruned sequence would restart at 0: refused.
      const Dim len = h->type.dims.at(1);
      std::map<Value *, Value *> gathered = {{pos, gp->output()}};
      for (auto &[index, later] : layers) {
        if (index <= spec.layer) continue;
        LayerParts lp = layerParts(*later, /*fused=*/false);
        Value *lpos = later->input(lp.posInput);
        if (lpos != pos && dependsOnTop(g, lpos, gh->output()))
          fail(
              "insert-ilsa: llm.layer ", index, " reads positions '", lpos->name,
              "' computed from the pruned sequence of layer ", spec.layer,
              " (they would restart at 0); the positions must be computed once, before the first ILSA layer");
        for (size_t i = 0; i < later->inputs.size(); ++i) {
          Value *in = later->inputs[i];
          if (i == lp.hInput || !in) continue;
          auto it = gathered.find(in);
          if (it == gathered.end()) {
            std::vector<int64_t> axes = sequenceAxes(*in, len);
            if (axes.empty() || dependsOnTop(g, in, gh->output())) continue;
            Value *v = in;
            for (int64_t axis : axes)
              v = g.addOp("Gather", {v, kept}, {{"axis", axis}}, {{in->name + ".ilsa_" + tag, in->type}})
                      ->output();
            it = gathered.emplace(in, v).first;
          }
          later->inputs[i] = it->second;
        }
      }
      if (keptOutputs_) g.outputs.push_back(kept);
      keptAt[spec.layer] = kept;
      visual = ilsaBudget(spec.prune, spec.recycle, visual).kept;
      keptAfter[spec.layer] = visual;
    }
    g.topoSort();
    g.eraseDeadOps();
    inferGraphTypes(g);
    return true;
  }

 private:
  std::vector<IlsaSpec> specs_;
  bool keptOutputs_;
};

}  // namespace

std::unique_ptr<Pass> createInsertIlsaPass(std::vector<IlsaSpec> specs, bool keptOutputs) {
  return std::make_unique<InsertIlsaPass>(std::move(specs), keptOutputs);
}

}  // namespace etac
