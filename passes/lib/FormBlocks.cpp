// form-blocks: outlines the model's building blocks into Block ops
// (ir/lib/ops/Structure.cpp). Blocks are recognised by structure, from each
// fused Attention outward, never by names or by one spelling:
//
//   sublayer   the residual stream value `in`, an Attention whose q is
//              computed from `in`, its output projection (any chain of ops
//              that read it and otherwise only constants: Linear, bias,
//              reshapes), the residual Add(in, .) in either operand order,
//              and for a post-norm sublayer (q read `in` itself, not a norm of
//              it) the norm of that Add. Self-attention when k is computed
//              from `in`, else cross-attention (k, v from a memory).
//   MLP        the next residual Add(s, f(s)) of the sublayer's output s with
//              f free of attention and with a projection (Linear, MatMul,
//              SwiGLU), plus the norm after it if post-norm.
//   llm.layer      a self-attention sublayer that is causal or has RoPE, + MLP
//   prenorm.block  a non-causal self-attention sublayer without RoPE, + MLP
//                  (pre- or post-norm); in the TFM tfm.block, else vit.block
//   decoder.layer  [a self-attention sublayer +] a cross-attention sublayer +
//                  MLP (a first layer whose self-attention reads only the
//                  learned queries is folded to a constant stream)
//   tfm            [x + E, the time embedding] a chain of prenorm.blocks, and
//                  the time-weighted sum after it: ops that read the chain's
//                  end and constants (Mul, MatMul, Einsum, ReduceSum, Div,
//                  reshapes), ending in the last arithmetic op, that reduce
//                  its element count (the frame axis)
//
// A block is the slice of ops between its entry values (the stream input, a
// memory) and its output (opsBetween), without the index computations that
// depend only on shapes (Positions, Range, cos/sin tables gathered by
// positions: they stay outside, as operands shared by the layers), and
// without ops whose values are also read outside the block. A block whose
// attention, residual Adds or MLP would be among those is not formed, and
// the reason is recorded as a remark (etac/passes/Remarks.h), as it is for
// every attention that no block takes.
// Blocks of one kind are numbered from 1 in graph order. Preserves the
// graph's values and names; the ops move into block bodies.
#include <functional>
#include <map>
#include <optional>
#include <set>

#include "Values.h"
#include "etac/ir/Error.h"
#include "etac/ir/OpKinds.h"
#include "etac/ir/Outline.h"
#include "etac/ir/PackedQkv.h"
#include "etac/passes/Pass.h"
#include "etac/passes/Remarks.h"

namespace etac {

namespace {

const char *kPass = "form-blocks";

bool isAttention(const Op *o) {
  return o && (o->kind == kind::Attention || o->kind == kind::ILSAAttention);
}
bool isNorm(const Op *o) {
  return o && (o->kind == kind::RMSNorm || o->kind == kind::LayerNormalization);
}
bool isConstant(const Value *v) {
  return constantOf(v) != nullptr;
}
bool isBlock(const Op *o, const std::string &kind) {
  return o && o->kind == kind::Block && o->getString("block", "") == kind;
}

// What the graph's structure says, for one state of the top level.
class Structure {
 public:
  explicit Structure(Graph &g) : g_(g) {
    for (const auto &o : g.ops())
      for (Value *in : o->inputs)
        if (in) users_[in].push_back(o.get());
  }
  Graph &graph() { return g_; }
  const Graph &graph() const { return g_; }

  const std::vector<Op *> &users(const Value *v) const {
    static const std::vector<Op *> none;
    auto it = users_.find(v);
    return it == users_.end() ? none : it->second;
  }
  // Number of readers, a graph output counting as one.
  size_t uses(const Value *v) const { return users(v).size() + (g_.isGraphOutput(v) ? 1 : 0); }

  // Whether v depends only on shapes and constants (Positions, Shape, ...).
  bool shapeOnly(const Value *v) const {
    if (!v) return true;
    auto it = shapeOnly_.find(v);
    if (it != shapeOnly_.end()) return it->second;
    const Op *p = v->producer;
    bool r = false;
    if (!p)
      r = false;
    else if (p->kind == kind::Constant || p->kind == kind::Shape || p->kind == kind::Size ||
             p->kind == kind::Positions)
      r = true;
    else {
      r = true;
      for (const Value *in : p->inputs) r = r && shapeOnly(in);
    }
    return shapeOnly_[v] = r;
  }

 private:
  Graph &g_;
  std::map<const Value *, std::vector<Op *>> users_;
  mutable std::map<const Value *, bool> shapeOnly_;
};

Value *otherOperand(const Op *add, const Value *v) {
  return add->input(0) == v ? add->input(1) : add->input(0);
}

// The residual Add after `v`: the chain of sole readers that read v and
// otherwise only constants (a projection, its bias, reshapes), up to the
// first Add of the chain's value with another non-constant value. Null, with
// `why`, if the chain branches or ends otherwise.
Op *residualAfter(Structure &s, Value *v, std::string &why) {
  for (int steps = 0; steps < 16; ++steps) {
    // Readers of the shape alone (a reshape's target computed by Shape) do
    // not branch the dataflow.
    std::vector<Op *> readers;
    for (Op *u : s.users(v))
      if (u->kind != kind::Shape && u->kind != kind::Size) readers.push_back(u);
    if (readers.size() != 1 || s.graph().isGraphOutput(v)) {
      why = "'" + v->name + "' read by " + std::to_string(readers.size()) + " ops" +
            (s.graph().isGraphOutput(v) ? " and a graph output" : "");
      return nullptr;
    }
    Op *u = readers.front();
    size_t others = 0;  // data operands besides v (shape operands do not count)
    for (Value *in : u->inputs) others += in && in != v && !isConstant(in) && !s.shapeOnly(in);
    // A constant of the full shape is a folded stream (a decoder layer after
    // learned queries), not a bias.
    Value *other = u->kind == kind::Add && u->inputs.size() == 2 ? otherOperand(u, v) : nullptr;
    if (other && (others == 1 || (isConstant(other) && other->type == u->output()->type))) return u;
    if (others != 0 || u->outputs.size() != 1 || isAttention(u)) {
      why = u->kind + " '" + u->output()->name + "' reading another value";
      return nullptr;
    }
    v = u->output();
  }
  why = "no residual Add within 16 ops";
  return nullptr;
}

// Whether `q` is computed from a norm of `in` (pre-norm); the norm if so.
Op *preNormOf(const Structure &s, const Value *in, const Value *q) {
  for (Op *u : s.users(in))
    if (isNorm(u) && dependsOn(q, u->output())) return u;
  return nullptr;
}

// A residual's value after its norm, for a post-norm sublayer.
Op *postNormOf(const Structure &s, Op *residual) {
  const std::vector<Op *> &us = s.users(residual->output());
  return s.uses(residual->output()) == 1 && us.size() == 1 && isNorm(us.front()) ? us.front() : nullptr;
}

struct Sublayer {
  Op *attention = nullptr;
  Value *in = nullptr;
  Op *residual = nullptr, *norm = nullptr;  // norm: post-norm only
  Value *out = nullptr;
  bool pre = false, cross = false;
  Value *memory = nullptr;  // cross: where k and v come from
};

// The value k (or v) is projected from: back through ops with one
// non-constant operand, as long as each value has one reader.
Value *memoryOf(const Structure &s, Value *k) {
  static const std::set<std::string> projection = {"Linear",    "MatMul",    "Add",   "Mul",   "Div",
                                                   "Reshape",   "Transpose", "Split", "Slice", "Squeeze",
                                                   "Unsqueeze", "Cast",      "Gather"};
  Value *v = k;
  for (int steps = 0; steps < 16; ++steps) {
    const Op *p = v->producer;
    if (!p || !projection.count(p->kind)) return v;
    Value *data = nullptr;
    size_t n = 0;
    for (Value *in : p->inputs)
      if (in && !isConstant(in)) data = in, ++n;
    if (n != 1) return v;
    v = data;
    if (s.uses(v) != 1) return v;
  }
  return v;
}

std::optional<Sublayer> sublayerOf(Structure &s, Op *a, std::string &why) {
  Sublayer sl;
  sl.attention = a;
  sl.residual = residualAfter(s, a->output(0), why);
  if (!sl.residual) {
    why = "after the attention, " + why;
    return std::nullopt;
  }
  // The residual's other operand is the stream; q must be computed from it
  // (or both be constants: a decoder layer after folded learned queries).
  Value *proj = sl.residual->input(0)->producer && dependsOn(sl.residual->input(0), a->output(0))
                    ? sl.residual->input(0)
                    : sl.residual->input(1);
  sl.in = otherOperand(sl.residual, proj);
  Value *q = a->input(0), *k = a->input(qkvOperand(*a, 1));  // k: operand 0 if packed
  if (!dependsOn(q, sl.in) && !(isConstant(sl.in) && s.shapeOnly(q))) {
    why = "the residual Add '" + sl.residual->output()->name + "' adds '" + sl.in->name +
          "', from which the attention's q is not computed";
    return std::nullopt;
  }
  sl.cross = !dependsOn(k, sl.in) || isConstant(sl.in);
  if (sl.cross) sl.memory = memoryOf(s, k);
  sl.pre = preNormOf(s, sl.in, q) != nullptr;
  sl.norm = sl.pre ? nullptr : postNormOf(s, sl.residual);
  sl.out = sl.norm ? sl.norm->output() : sl.residual->output();
  return sl;
}

struct Mlp {
  Op *residual = nullptr, *norm = nullptr;
  Value *out = nullptr;
};

// The MLP sublayer reading `in` (the attention sublayer's output).
std::optional<Mlp> mlpAfter(Structure &s, Value *in, bool pre, std::string &why) {
  std::string found;
  for (Op *u : s.users(in)) {
    if (u->kind != kind::Add || u->inputs.size() != 2 || u->input(0) == u->input(1)) continue;
    Value *f = otherOperand(u, in);
    if (isConstant(f) || !dependsOn(f, in)) continue;
    std::vector<Op *> ops = opsBetween(s.graph(), {in}, {f});
    bool attention = false, projection = false;
    for (Op *o : ops) {
      attention = attention || isAttention(o) || o->kind == kind::Softmax;
      projection =
          projection || o->kind == kind::Linear || o->kind == kind::MatMul || o->kind == kind::SwiGLU;
    }
    if (attention) {
      found = "the next residual Add '" + u->output()->name + "' adds an attention";
      continue;
    }
    if (!projection) {
      found = "the next residual Add '" + u->output()->name + "' adds no projection";
      continue;
    }
    Mlp m;
    m.residual = u;
    m.norm = pre ? nullptr : postNormOf(s, u);
    m.out = m.norm ? m.norm->output() : u->output();
    return m;
  }
  why = found.empty() ? "no residual Add(x, f(x)) reads the attention sublayer's output '" + in->name + "'"
                      : found;
  return std::nullopt;
}

bool hasRope(const Op *a) {
  if (a->kind == kind::ILSAAttention) return true;
  if (a->input(4)) return true;
  const Op *q = a->input(0)->producer;
  return q && q->kind == kind::RotaryEmbedding;
}

// A candidate block: its kind, boundary and the ops that must be inside.
struct Candidate {
  std::string kind;
  std::vector<Value *> entries, exits;
  std::vector<Op *> core;
};

// The candidate around attention `a`, or nullopt with `why`.
std::optional<Candidate> candidateAt(Structure &s, Op *a, std::string &why) {
  std::optional<Sublayer> sl = sublayerOf(s, a, why);
  if (!sl) return std::nullopt;
  Candidate c;
  c.core = {a, sl->residual};
  if (sl->norm) c.core.push_back(sl->norm);
  c.entries = {sl->in};
  if (sl->cross) {
    c.kind = "decoder.layer";
    c.entries.push_back(sl->memory);
    // A self-attention sublayer before it, whose output is this one's stream.
    const Op *n = sl->in->producer;
    if (n && !isConstant(sl->in)) {
      Op *r = isNorm(n) ? const_cast<Op *>(n)->input(0)->producer : const_cast<Op *>(n);
      std::string ignored;
      for (const auto &op : s.graph().ops()) {
        Op *o = op.get();
        if (!isAttention(o) || o == a) continue;
        std::optional<Sublayer> self = sublayerOf(s, o, ignored);
        if (self && !self->cross && self->out == sl->in && self->residual == r) {
          c.entries[0] = self->in;
          c.core.push_back(o), c.core.push_back(self->residual);
          if (self->norm) c.core.push_back(self->norm);
          break;
        }
      }
    }
  } else {
    c.kind = a->getInt("causal", 0) == 1 || hasRope(a) ? "llm.layer" : "prenorm.block";
  }
  std::optional<Mlp> mlp = mlpAfter(s, sl->out, sl->pre, why);
  if (!mlp) return std::nullopt;
  c.core.push_back(mlp->residual);
  if (mlp->norm) c.core.push_back(mlp->norm);
  c.exits = {mlp->out};
  return c;
}

// The ops of a candidate (see the file comment); nullopt with `why` if a core
// op is shared with the outside.
std::optional<std::vector<Op *>> blockOps(Structure &s, const Candidate &c, std::string &why) {
  std::vector<Op *> slice = opsBetween(s.graph(), c.entries, c.exits);
  // Index computations from the shapes of values outside the block (the
  // entries' Positions, Shape, Range, tables gathered by them) stay outside;
  // a Shape of a value computed inside (a reshape's target) stays inside.
  std::set<Op *> in;
  std::set<const Value *> outsideIndex;
  for (Op *o : slice) {
    bool index = o->kind != kind::Block;
    if (o->kind == kind::Shape || o->kind == kind::Size || o->kind == kind::Positions) {
      const Value *x = o->input(0);
      index = !x || !x->producer || !in.count(x->producer);
    } else {
      for (const Value *x : o->inputs)
        index = index &&
                (!x || isConstant(x) || outsideIndex.count(x) || (s.shapeOnly(x) && !in.count(x->producer)));
    }
    if (index)
      for (const Value *v : o->outputs) outsideIndex.insert(v);
    else
      in.insert(o);
  }
  std::set<const Value *> exits(c.exits.begin(), c.exits.end());
  std::string firstShared;  // the first value read outside (graph order), for the remark
  auto readerOutside = [&](const Value *v) -> std::string {
    if (exits.count(v)) return "";
    if (s.graph().isGraphOutput(v)) return "a graph output";
    for (Op *u : s.users(v))
      if (!in.count(u)) return u->kind + " '" + u->output()->name + "'";
    return "";
  };
  for (Op *o : slice)
    for (const Value *v : o->outputs)
      if (in.count(o) && firstShared.empty() && !readerOutside(v).empty())
        firstShared =
            "'" + v->name + "' is also read outside the " + c.kind + " (by " + readerOutside(v) + ")";
  for (bool changed = true; changed;) {
    changed = false;
    for (auto it = in.begin(); it != in.end();) {
      bool shared = false;
      for (const Value *v : (*it)->outputs) shared = shared || !readerOutside(v).empty();
      if (shared)
        it = in.erase(it), changed = true;
      else
        ++it;
    }
  }
  for (Op *o : c.core)
    if (!in.count(o)) {
      why = firstShared;
      return std::nullopt;
    }
  std::vector<Op *> ops;
  for (Op *o : slice)
    if (in.count(o)) ops.push_back(o);
  return ops;
}

// Outlines the last block of `kind` (from the end of the graph); false if
// none. Attentions that yield a candidate of another kind are skipped.
bool outlineLast(Graph &g, const std::string &kind) {
  Structure s(g);
  std::vector<Op *> attentions;
  for (const auto &o : g.ops())
    if (isAttention(o.get())) attentions.push_back(o.get());
  for (auto it = attentions.rbegin(); it != attentions.rend(); ++it) {
    std::string why;
    std::optional<Candidate> c = candidateAt(s, *it, why);
    if (!c || c->kind != kind) continue;
    std::optional<std::vector<Op *>> ops = blockOps(s, *c, why);
    if (!ops) continue;
    try {
      outlineBlock(g, *ops, kind, 0);
    } catch (const Error &) {
      continue;  // not convex: reported with the leftovers
    }
    return true;
  }
  return false;
}

// The time-weighted sum after `y`: the ops of the chain, or empty.
std::vector<Op *> weightedSumAfter(const Structure &s, Value *y) {
  static const std::set<std::string> chainKinds = {"Mul",     "Div",      "ReduceSum", "MatMul",
                                                   "Linear",  "Einsum",   "Transpose", "Reshape",
                                                   "Squeeze", "Unsqueeze"};
  static const std::set<std::string> arithmetic = {"Mul", "Div", "ReduceSum", "MatMul", "Linear", "Einsum"};
  std::vector<Op *> chain;
  size_t lastArith = 0;
  bool reduced = false;
  Value *v = y;
  auto numel = [](const Value *x) -> std::optional<int64_t> {
    if (!x->type.ranked) return std::nullopt;
    int64_t n = 1;
    for (const Dim &d : x->type.dims) {
      if (!d.isConstant()) return std::nullopt;
      n *= d.value();
    }
    return n;
  };
  while (s.uses(v) == 1 && s.users(v).size() == 1) {
    Op *u = s.users(v).front();
    // Once the frame axis is summed away, only the normalisation follows.
    auto now = numel(v), start = numel(y);
    if (now && start && *now < *start && u->kind != kind::Div && u->kind != kind::Mul &&
        u->kind != kind::Squeeze)
      break;
    size_t others = 0;
    for (Value *in : u->inputs) others += in && in != v && !isConstant(in);
    if (!chainKinds.count(u->kind) || others || u->outputs.size() != 1) break;
    chain.push_back(u);
    if (arithmetic.count(u->kind)) lastArith = chain.size();
    reduced = reduced || u->kind == kind::ReduceSum || u->kind == kind::MatMul || u->kind == kind::Linear ||
              u->kind == kind::Einsum;
    v = u->output();
  }
  chain.resize(lastArith);
  if (chain.empty() || !reduced) return {};
  auto before = numel(y), after = numel(chain.back()->output());
  if (!before || !after || *after >= *before) return {};
  return chain;
}

// The TFM around already outlined encoder blocks.
bool outlineTfm(Graph &g) {
  Structure s(g);
  for (auto it = g.ops().rbegin(); it != g.ops().rend(); ++it) {
    Op *last = it->get();
    if (!isBlock(last, "prenorm.block")) continue;
    std::vector<Op *> sum = weightedSumAfter(s, last->output());
    if (sum.empty()) continue;
    std::vector<Op *> chain{last};
    Value *v = last->input(0);
    while (isBlock(v->producer, "prenorm.block") && v->producer->outputs.size() == 1 && s.uses(v) == 1) {
      chain.insert(chain.begin(), v->producer);
      v = v->producer->input(0);
    }
    std::vector<Op *> ops;
    Op *add = v->producer;
    if (add && add->kind == kind::Add && s.uses(v) == 1 &&
        (isConstant(add->input(0)) || isConstant(add->input(1))))
      ops.push_back(add);  // the time embedding
    for (Op *b : chain) b->attrs["block"] = std::string("tfm.block");
    ops.insert(ops.end(), chain.begin(), chain.end());
    ops.insert(ops.end(), sum.begin(), sum.end());
    outlineBlock(g, ops, "tfm", 0);
    return true;
  }
  return false;
}

// After outlining: why each attention left at the top level has no block.
void remarkLeftovers(Graph &g) {
  if (!remarksEnabled()) return;
  Structure s(g);
  for (const auto &o : g.ops()) {
    if (!isAttention(o.get())) continue;
    std::string why;
    std::optional<Candidate> c = candidateAt(s, o.get(), why);
    if (c && blockOps(s, *c, why)) why = "a region that is not convex (a path leaves it and comes back)";
    remarkMissed(kPass, {o.get()}, "building block around Attention",
                 "a self- or cross-attention sublayer and an MLP between residual Adds", why);
  }
}

class FormBlocksPass : public Pass {
 public:
  std::string name() const override { return kPass; }
  std::string description() const override {
    return "Outline ViT blocks, the TFM, LLM decoder layers and action-decoder layers into Block ops";
  }
  std::vector<std::string> needs() const override { return {"attention-fused"}; }
  std::vector<std::string> establishes() const override { return {"blocks-formed"}; }
  bool run(Graph &g) override {
    bool changed = false;
    for (const char *kind : {"llm.layer", "decoder.layer", "prenorm.block"})
      while (outlineLast(g, kind)) changed = true;
    while (outlineTfm(g)) changed = true;
    remarkLeftovers(g);
    // Encoder blocks outside the TFM are the ViT's; then number every kind.
    std::map<std::string, int64_t> count;
    for (const auto &o : g.ops()) {
      if (o->kind != kind::Block) continue;
      if (isBlock(o.get(), "prenorm.block")) o->attrs["block"] = std::string("vit.block");
      o->attrs["index"] = ++count[o->getString("block", "")];
      if (isBlock(o.get(), "tfm")) {
        int64_t inner = 0;
        for (const auto &b : o->regions.at(0)->ops())
          if (b->kind == kind::Block) b->attrs["index"] = ++inner;
      }
    }
    if (changed) g.eraseDeadOps();  // the outer copies of constants moved into bodies
    return changed;
  }
};

}  // namespace

std::unique_ptr<Pass> createFormBlocksPass() {
  return std::make_unique<FormBlocksPass>();
}

}  // namespace etac
