// Missed-optimization remarks (etac/passes/Remarks.h): the sink, and the
// report of what the pipeline left unfused, with a structural diagnosis of
// each leftover when no pass recorded a reason.
#include "etac/passes/Remarks.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <optional>
#include <set>
#include <sstream>

#include "etac/ir/OpKinds.h"

namespace etac {

namespace {

thread_local RemarkSink *currentSink = nullptr;

const Op *producer(const Value *v) {
  return v ? v->producer : nullptr;
}

bool isConstant(const Value *v) {
  return constantOf(v) != nullptr;
}

std::string kindsOf(const std::vector<const Op *> &ops) {
  std::string s;
  for (const Op *o : ops) s += (s.empty() ? "" : " -> ") + o->kind;
  return s;
}

std::string intsText(const std::vector<int64_t> &v) {
  std::string s = "[";
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + std::to_string(v[i]);
  return s + "]";
}

int64_t rankOf(const Value *v) {
  return v && v->type.ranked ? static_cast<int64_t>(v->type.rank()) : -1;
}

// Users of every value, over one graph (a body's ops read only that body).
using Users = std::map<const Value *, std::vector<const Op *>>;

Users usersOf(const Graph &g) {
  Users u;
  for (const auto &o : g.ops())
    for (const Value *in : o->inputs)
      if (in) u[in].push_back(o.get());
  return u;
}

// The score MatMul above a Softmax: through the scale and mask ops (Add, Sub,
// Mul, Div, Where, Cast), at most four deep; the ops passed are collected.
const Op *scoreMatMul(const Value *v, std::vector<const Op *> &chain, int depth = 0) {
  const Op *p = producer(v);
  if (!p || depth > 4) return nullptr;
  if (p->kind == kind::MatMul) {
    chain.push_back(p);
    return p;
  }
  static const std::set<std::string> through = {"Add", "Sub", "Mul", "Div", "Where", "Cast"};
  if (!through.count(p->kind)) return nullptr;
  for (const Value *in : p->inputs) {
    if (!in || isConstant(in)) continue;
    size_t mark = chain.size();
    if (const Op *m = scoreMatMul(in, chain, depth + 1)) {
      chain.push_back(p);
      return m;
    }
    chain.resize(mark);
  }
  return nullptr;
}

// The MatMul that applies the probabilities (through Casts).
const Op *valueMatMul(const Value *v, const Users &users, std::vector<const Op *> &chain) {
  for (int depth = 0; depth < 3; ++depth) {
    auto it = users.find(v);
    if (it == users.end()) return nullptr;
    const Op *cast = nullptr;
    for (const Op *u : it->second) {
      if (u->kind == kind::MatMul && u->input(0) == v) {
        chain.push_back(u);
        return u;
      }
      if (u->kind == kind::Cast) cast = u;
    }
    if (!cast) return nullptr;
    chain.push_back(cast);
    v = cast->output();
  }
  return nullptr;
}

// Why an attention-like chain did not fuse, as far as the structure tells.
std::pair<std::string, std::string> attentionDiagnosis(const Op &softmax,
                                                       const std::vector<const Op *> &before) {
  int64_t rank = rankOf(softmax.input(0));
  int64_t axis = softmax.getInt("axis", -1);
  if (rank > 0 && axis != -1 && axis != rank - 1)
    return {"softmax over the last (key) axis",
            "axis " + std::to_string(axis) + " of rank " + std::to_string(rank)};
  // Fusion needs the shapes: a score matrix of unknown dims cannot be matched.
  for (const Op *o : before)
    for (const Value *out : o->outputs)
      for (const Dim &d : out->type.ranked ? out->type.dims : std::vector<Dim>{Dim::unknown()})
        if (d.isUnknown())
          return {"scores of static or symbolic shape (shape inference)",
                  "'" + out->name + "' " + out->type.str()};
  for (const Op *o : before) {
    if (o->kind != kind::Mul && o->kind != kind::Div) continue;
    for (size_t i = 0; i < o->inputs.size(); ++i) {
      const Value *in = o->input(i);
      bool fromScores = false;
      for (const Op *c : before) fromScores = fromScores || (in && in->producer == c);
      if (in && !fromScores && !isConstant(in))
        return {"a constant scale", o->kind + " by '" + in->name + "' (" +
                                        (in->producer ? in->producer->kind : std::string("graph input")) +
                                        "), not a constant"};
    }
  }
  return {
      "a spelling fuse-attention recognises (heads split, q k^T, constant scale, mask, softmax(-1), @ v, "
      "heads merged)",
      kindsOf(before) + " -> Softmax"};
}

// The axes of a ReduceMean (attribute, or constant operand from opset 18).
std::optional<std::vector<int64_t>> reduceAxes(const Op &r) {
  if (r.hasAttr("axes")) return r.getInts("axes");
  if (const Value *a = r.input(1); a && isConstant(a)) return a->producer->getTensor("value").toInts();
  return std::nullopt;
}

// x*x, Pow(x, 2): x; else null.
const Value *squared(const Value *v) {
  const Op *p = producer(v);
  if (!p) return nullptr;
  if (p->kind == kind::Mul && p->input(0) == p->input(1)) return p->input(0);
  if (p->kind == kind::Pow && isConstant(p->input(1))) {
    const Tensor &t = p->input(1)->producer->getTensor("value");
    if (t.numel() == 1 && t.getDouble(0) == 2) return p->input(0);
  }
  return nullptr;
}

// Whether v reaches a Sqrt/Rsqrt/Reciprocal/Div within a few element-wise steps.
bool reachesRoot(const Value *v, const Users &users, int depth = 0) {
  auto it = users.find(v);
  if (it == users.end() || depth > 3) return false;
  for (const Op *u : it->second) {
    if (u->kind == kind::Sqrt || u->kind == kind::Reciprocal || u->kind == kind::Div) return true;
    if ((u->kind == kind::Add || u->kind == kind::Cast) && reachesRoot(u->output(), users, depth + 1))
      return true;
  }
  return false;
}

const Remark *recordedFor(const RemarkSink &sink, const std::string &node) {
  const Remark *found = nullptr;
  for (const Remark &r : sink.remarks)
    if (std::find(r.nodes.begin(), r.nodes.end(), node) != r.nodes.end()) found = &r;
  return found;
}

std::vector<std::string> namesOf(const std::vector<const Op *> &ops) {
  std::vector<std::string> names;
  for (const Op *o : ops) names.push_back(onnxNodeName(*o));
  return names;
}

struct Reporter {
  const RemarkSink &sink;
  std::vector<Remark> out;
  std::set<std::string> done;  // anchor nodes reported

  // The recorded remark naming the anchor, else the given diagnosis. A
  // remark the fallback's own pass recorded names the chain as seen here
  // (the pass may have stopped before it saw all of it).
  void report(const Op &anchor, std::vector<const Op *> ops, Remark fallback) {
    std::string name = onnxNodeName(anchor);
    if (!done.insert(name).second) return;
    if (const Remark *r = recordedFor(sink, name)) {
      out.push_back(*r);
      if (r->pass == fallback.pass && !ops.empty()) out.back().nodes = namesOf(ops);
      return;
    }
    fallback.nodes = namesOf(ops);
    out.push_back(std::move(fallback));
  }

  void graph(const Graph &g) {
    Users users = usersOf(g);
    for (const auto &op : g.ops()) {
      const Op &o = *op;
      if (o.kind == kind::Softmax) {
        std::vector<const Op *> before, after;
        const Op *qk = scoreMatMul(o.input(0), before);
        const Op *av = valueMatMul(o.output(), users, after);
        std::vector<const Op *> ops = before;
        ops.push_back(&o);
        ops.insert(ops.end(), after.begin(), after.end());
        if (qk && av) {
          auto [expected, found] = attentionDiagnosis(o, before);
          report(o, ops,
                 {"fuse-attention",
                  {},
                  "attention (MatMul -> [scale/mask] -> Softmax -> MatMul)",
                  expected,
                  found});
        } else {
          std::string up = o.input(0) && o.input(0)->producer ? o.input(0)->producer->kind : "graph input";
          auto it = users.find(o.output());
          std::string down = it == users.end() || it->second.empty() ? "nothing" : it->second.front()->kind;
          report(o, {&o},
                 {"fuse-attention",
                  {},
                  "attention (MatMul -> [scale/mask] -> Softmax -> MatMul)",
                  "a Softmax between two MatMuls",
                  up + " -> Softmax -> " + down});
        }
      } else if (o.kind == kind::Div && producer(o.input(0)) && producer(o.input(0))->kind == kind::Exp &&
                 producer(o.input(1)) && producer(o.input(1))->kind == kind::ReduceSum) {
        // A softmax written out that fuse-softmax left: e / sum(e).
        const Op *e = producer(o.input(0)), *sum = producer(o.input(1));
        std::string found;
        if (sum->input(0) != e->output())
          found = "the sum is of %" + sum->input(0)->name + ", not of the divided %" + e->output()->name;
        else if (sum->getInt("keepdims", 1) != 1)
          found = "ReduceSum without keepdims (the sums broadcast along another axis)";
        else if (sum->inputs.size() < 2 || !isConstant(sum->input(1)))
          found = "ReduceSum without constant axes";
        else
          found = "Div(Exp, ReduceSum) left unfused";
        report(o, {e, sum, &o},
               {"fuse-softmax",
                {},
                "softmax (exp(x - m) / sum(exp(x - m)))",
                "the sum of the same exp over one axis, keepdims",
                found});
      } else if (o.kind == kind::ReduceMean && reachesRoot(o.output(), users)) {
        const Value *x = squared(o.input(0));
        const Op *sub = x ? producer(x) : nullptr;
        bool layerNorm = sub && sub->kind == kind::Sub;
        if (!x) continue;  // not a mean of squares: not norm-like
        std::string pattern = layerNorm ? "layernorm (mean of (x - mean(x))^2, then a root)"
                                        : "rmsnorm (mean of x*x, then a root)";
        std::string pass = layerNorm ? "fuse-layernorm" : "fuse-rmsnorm";
        std::vector<const Op *> ops = {producer(o.input(0)), &o};
        auto axes = reduceAxes(o);
        int64_t rank = rankOf(o.input(0));
        bool lastOnly = axes && axes->size() == 1 && ((*axes)[0] == -1 || (*axes)[0] == rank - 1);
        if (!lastOnly)
          report(
              o, ops,
              {pass,
               {},
               pattern,
               "the mean over the last axis only",
               axes ? "axes " + intsText(*axes) + " of rank " + std::to_string(rank) : "no constant axes"});
        else
          report(o, ops,
                 {pass,
                  {},
                  pattern,
                  "a spelling " + pass + " recognises",
                  "ReduceMean(" + producer(o.input(0))->kind + ") left unfused"});
      }
      for (const auto &body : o.regions) graph(*body);
    }
  }
};

}  // namespace

std::string Remark::line() const {
  std::string names;
  for (const std::string &n : nodes) names += (names.empty() ? "" : ", ") + n;
  if (names.empty()) names = "(graph)";
  return "remark: " + pass + ": " + names + ": " + pattern + ": expected " + expected + ", found " + found;
}

ScopedRemarks::ScopedRemarks(RemarkSink &sink) : previous_(currentSink) {
  currentSink = &sink;
}
ScopedRemarks::~ScopedRemarks() {
  currentSink = previous_;
}

bool remarksEnabled() {
  return currentSink != nullptr;
}

void remarkMissed(const std::string &pass, const std::vector<const Op *> &ops, const std::string &pattern,
                  const std::string &expected, const std::string &found) {
  if (!currentSink) return;
  currentSink->remarks.push_back({pass, namesOf(ops), pattern, expected, found});
}

std::string onnxNodeName(const Op &op) {
  if (op.outputs.empty() || !op.outputs[0]) return op.kind;
  const std::string &n = op.outputs[0]->name;
  size_t at = n.rfind("_output_");
  if (at != std::string::npos && at > 0 && at + 8 < n.size() &&
      n.find_first_not_of("0123456789", at + 8) == std::string::npos)
    return n.substr(0, at);
  return n;
}

std::vector<Remark> missedFusionReport(const Graph &g, const RemarkSink &recorded) {
  Reporter r{recorded, {}, {}};
  r.graph(g);
  // Fused attention that no block took, and block kinds of which there is none.
  bool attention = false;
  std::map<std::string, int> blocks;
  walkOps(g, [&](const Op &o) {
    attention =
        attention || o.kind == kind::Attention || o.kind == kind::ILSAAttention || o.kind == kind::Softmax;
    if (o.kind == kind::Block) ++blocks[o.getString("block", "")];
  });
  for (const auto &op : g.ops())
    if (op->kind == kind::Attention || op->kind == kind::ILSAAttention)
      r.report(*op, {op.get()},
               {"form-blocks",
                {},
                "building block around Attention",
                "a self- or cross-attention sublayer and an MLP "
                "between residual Adds",
                "no block (no reason recorded)"});
  if (!attention) return r.out;
  static const std::vector<std::pair<std::string, std::string>> kinds = {
      {"vit.block", "a non-causal self-attention sublayer and an MLP sublayer, outside the TFM"},
      {"tfm",
       "encoder blocks after a time-embedding Add, then a time-weighted sum (Mul or MatMul, ReduceSum, Div)"},
      {"llm.layer", "a causal or RoPE self-attention sublayer and an MLP sublayer (residual Adds, norms)"},
      {"decoder.layer", "a cross-attention sublayer (k, v from a memory) and an MLP sublayer"}};
  for (const auto &[kind, expected] : kinds)
    if (!blocks.count(kind)) {
      // A form-blocks remark for the kind as a whole, if one was recorded.
      const Remark *why = nullptr;
      for (const Remark &rm : recorded.remarks)
        if (rm.pass == "form-blocks" && rm.pattern == kind && rm.nodes.empty()) why = &rm;
      r.out.push_back(why ? *why : Remark{"form-blocks", {}, kind, expected, "none formed"});
    }
  return r.out;
}

}  // namespace etac
