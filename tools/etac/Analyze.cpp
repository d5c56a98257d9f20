#include "Analyze.h"

#include <llvm/Support/FormatVariadic.h>
#include <llvm/Support/JSON.h>
#include <llvm/Support/raw_os_ostream.h>

#include <cstdio>
#include <iomanip>
#include <ostream>
#include <set>

#include "etac/ir/Error.h"
#include "etac/ir/OpKinds.h"

namespace etac {

namespace {

std::string fixed(double x, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, x);
  return buf;
}

std::string giga(double x) {
  return fixed(x / 1e9, 3);
}
std::string mib(double x) {
  return fixed(x / (1024.0 * 1024.0), 2);
}

std::string dimsText(const SymbolBindings &dims) {
  std::string s;
  for (const auto &[k, v] : dims) s += (s.empty() ? "" : ", ") + k + "=" + std::to_string(v);
  return s.empty() ? "(no symbolic dims)" : s;
}

// A table: a label column and one column per config.
class Table {
 public:
  explicit Table(std::vector<std::string> header) { rows_.push_back(std::move(header)); }
  void row(std::vector<std::string> r) { rows_.push_back(std::move(r)); }
  void print(std::ostream &os) const {
    std::vector<size_t> w;
    for (const auto &r : rows_)
      for (size_t i = 0; i < r.size(); ++i) {
        if (w.size() <= i) w.push_back(0);
        w[i] = std::max(w[i], r[i].size());
      }
    for (const auto &r : rows_) {
      for (size_t i = 0; i < r.size(); ++i) {
        if (i == 0)
          os << std::left << std::setw(static_cast<int>(w[i])) << r[i];
        else
          os << "  " << std::right << std::setw(static_cast<int>(w[i])) << r[i];
      }
      os << "\n";
    }
  }

 private:
  std::vector<std::vector<std::string>> rows_;
};

std::vector<std::string> header(const std::string &label, const std::vector<AnalyzedConfig> &configs) {
  std::vector<std::string> h{label};
  for (const auto &c : configs) h.push_back(c.name);
  return h;
}

// Keys of a per-config map, in first-seen order over the configs.
template <typename F>
std::vector<std::string> keysInOrder(const std::vector<AnalyzedConfig> &configs, F keysOf) {
  std::vector<std::string> out;
  std::set<std::string> seen;
  for (const auto &c : configs)
    for (const std::string &k : keysOf(c))
      if (seen.insert(k).second) out.push_back(k);
  return out;
}

}  // namespace

std::vector<int64_t> llmSequenceLengths(const Graph &g, const SymbolBindings &dims) {
  std::vector<int64_t> out;
  for (const auto &op : g.ops()) {
    if (op->kind != kind::Block || op->getString("block", "") != "llm.layer") continue;
    const Value *h = op->output(0);
    for (const auto &user : g.ops())  // the ILSA gather of the layer's output, if any
      if (user->kind == kind::Gather && user->input(0) == h && user->input(1)->producer &&
          user->input(1)->producer->kind == kind::ILSASelect)
        h = user->output();
    std::optional<int64_t> n = h->type.rank() == 3 ? h->type.dims[1].evaluate(dims) : std::nullopt;
    out.push_back(n.value_or(-1));
  }
  return out;
}

StreamCost streamCost(const Graph &g, const SymbolBindings &dims) {
  FramePrefix p = findFramePrefix(g);
  StreamCost s;
  s.images = "%" + p.images->name + " " + p.images->type.str();
  s.frameAxis = p.imageAxis;
  s.frames = p.frames;
  s.ops = p.ops.size();
  for (const Op *op : p.ops) s.blocks += op->kind == kind::Block;
  s.prefixFlops = framePrefixFlops(p, dims);
  s.endOp = p.endOp;
  s.reason = p.reason;
  if (s.prefixFlops <= 0) {
    if (p.endOp.empty()) fail("no frame-separable prefix: nothing is computed from the frames of ", s.images);
    fail("no frame-separable prefix: ", p.endOp,
         p.endMixes ? " mixes frames first: " : " is not per frame: ", p.reason);
  }
  return s;
}

void printAnalysisTable(std::ostream &os, const Analysis &a) {
  const std::vector<AnalyzedConfig> &configs = a.configs;
  const AnalyzedConfig &dense = configs.front();
  os << "etac analyze: " << a.model << " at " << dimsText(a.dims) << "\n";
  os << "parameters: " << fixed(a.parameters.elements, 0) << " (" << mib(a.parameters.bytes) << " MiB; "
     << fixed(dense.cost.parameters, 0) << " after constant folding)\n\n";

  Table t(header("", configs));
  auto add = [&](const std::string &label, auto f) {
    std::vector<std::string> r{label};
    for (const auto &c : configs) r.push_back(f(c));
    t.row(r);
  };
  add("GFLOPs", [](const AnalyzedConfig &c) { return giga(c.cost.flops); });
  add("GMACs (matrix products)", [](const AnalyzedConfig &c) { return giga(c.cost.macs); });
  add("FLOPs vs dense",
      [&](const AnalyzedConfig &c) { return fixed(100 * c.cost.flops / dense.cost.flops, 1) + "%"; });
  add("activations (MiB, sum)", [](const AnalyzedConfig &c) { return mib(c.cost.activationBytes); });
  add("largest activation (MiB)", [](const AnalyzedConfig &c) { return mib(c.cost.largestActivationBytes); });
  add("ops", [](const AnalyzedConfig &c) { return std::to_string(c.cost.ops); });
  t.print(os);

  os << "\nGFLOPs per block\n";
  Table b(header("block", configs));
  for (const std::string &k :
       keysInOrder(configs, [](const AnalyzedConfig &c) { return c.cost.blockOrder; })) {
    std::vector<std::string> r{k};
    for (const auto &c : configs)
      r.push_back(c.cost.byBlock.count(k) ? giga(c.cost.byBlock.at(k).flops) : "-");
    b.row(r);
  }
  b.print(os);

  os << "\nGFLOPs per op kind\n";
  Table k(header("op", configs));
  for (const std::string &kind : keysInOrder(configs, [](const AnalyzedConfig &c) {
         std::vector<std::string> v;
         for (const auto &[name, cost] : c.cost.byKind) v.push_back(name);
         return v;
       })) {
    std::vector<std::string> r{kind};
    for (const auto &c : configs)
      r.push_back(c.cost.byKind.count(kind) ? giga(c.cost.byKind.at(kind).flops) : "-");
    k.row(r);
  }
  k.print(os);

  if (!dense.seqLenAfterLayer.empty()) {
    os << "\nsequence length after each LLM layer\n";
    Table s(header("layer", configs));
    for (size_t i = 0; i < dense.seqLenAfterLayer.size(); ++i) {
      std::vector<std::string> r{std::to_string(i + 1)};
      for (const auto &c : configs)
        r.push_back(i < c.seqLenAfterLayer.size() ? std::to_string(c.seqLenAfterLayer[i]) : "-");
      s.row(r);
    }
    s.print(os);
  }
  if (dense.stream) {
    const StreamCost &st = *dense.stream;
    os << "\nstreaming (frame-separable prefix of " << st.images << ", frame axis " << st.frameAxis
       << ", F = " << st.frames << ")\n";
    os << "prefix: " << st.ops << " ops (" << st.blocks << " blocks), per frame; ends at " << st.endOp << ": "
       << st.reason << "\n";
    Table s(header("", configs));
    auto add = [&](const std::string &label, auto f) {
      std::vector<std::string> r{label};
      for (const auto &c : configs) r.push_back(c.stream ? f(c) : "-");
      s.row(r);
    };
    add("prefix GFLOPs, one frame", [](const AnalyzedConfig &c) { return giga(c.stream->frameFlops()); });
    add("prefix GFLOPs, all frames", [](const AnalyzedConfig &c) { return giga(c.stream->prefixFlops); });
    add("full run GFLOPs", [](const AnalyzedConfig &c) { return giga(c.cost.flops); });
    add("one tick GFLOPs", [](const AnalyzedConfig &c) { return giga(c.stream->tickFlops(c.cost.flops)); });
    add("tick / full run",
        [](const AnalyzedConfig &c) { return fixed(c.stream->tickFlops(c.cost.flops) / c.cost.flops, 3); });
    add("tick / dense full run", [&](const AnalyzedConfig &c) {
      return fixed(c.stream->tickFlops(c.cost.flops) / dense.cost.flops, 3);
    });
    s.print(os);
  }
  for (const auto &c : configs)
    for (const auto &[kind, n] : c.cost.uncounted)
      os << "note: " << c.name << ": " << n << " " << kind
         << " op(s) have no cost rule and are not counted\n";
}

void printAnalysisJson(std::ostream &os, const Analysis &a) {
  namespace json = llvm::json;
  auto costObject = [](const OpCost &c) { return json::Object{{"flops", c.flops}, {"macs", c.macs}}; };
  json::Array cfgs;
  for (const auto &c : a.configs) {
    json::Object byKind, byBlock, uncounted;
    for (const auto &[k, v] : c.cost.byKind) byKind[k] = costObject(v);
    for (const auto &[k, v] : c.cost.byBlock) byBlock[k] = costObject(v);
    for (const auto &[k, v] : c.cost.uncounted) uncounted[k] = static_cast<int64_t>(v);
    json::Array seq;
    for (int64_t n : c.seqLenAfterLayer) seq.push_back(n);
    json::Value stream = nullptr;
    if (c.stream)
      stream = json::Object{{"images", c.stream->images},
                            {"frame_axis", c.stream->frameAxis},
                            {"frames", c.stream->frames},
                            {"prefix_ops", static_cast<int64_t>(c.stream->ops)},
                            {"prefix_blocks", static_cast<int64_t>(c.stream->blocks)},
                            {"prefix_flops", c.stream->prefixFlops},
                            {"prefix_flops_one_frame", c.stream->frameFlops()},
                            {"tick_flops", c.stream->tickFlops(c.cost.flops)},
                            {"tick_ratio", c.stream->tickFlops(c.cost.flops) / c.cost.flops},
                            {"ends_at", c.stream->endOp},
                            {"ends_because", c.stream->reason}};
    cfgs.push_back(json::Object{{"name", c.name},
                                {"stream", std::move(stream)},
                                {"flops", c.cost.flops},
                                {"macs", c.cost.macs},
                                {"constants_after_folding", c.cost.parameters},
                                {"activation_bytes", c.cost.activationBytes},
                                {"largest_activation_bytes", c.cost.largestActivationBytes},
                                {"ops", static_cast<int64_t>(c.cost.ops)},
                                {"by_kind", std::move(byKind)},
                                {"by_block", std::move(byBlock)},
                                {"block_order", json::Array(c.cost.blockOrder)},
                                {"uncounted", std::move(uncounted)},
                                {"seq_len_after_layer", std::move(seq)}});
  }
  json::Object d;
  for (const auto &[k, v] : a.dims) d[k] = v;
  json::Value root = json::Object{{"model", a.model},
                                  {"dims", std::move(d)},
                                  {"parameters", a.parameters.elements},
                                  {"parameter_bytes", a.parameters.bytes},
                                  {"configs", std::move(cfgs)}};
  llvm::raw_os_ostream out(os);
  out << llvm::formatv("{0:2}", root) << "\n";
}

}  // namespace etac
