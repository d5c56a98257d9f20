#include "etac/passes/PassManager.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <set>
#include <sstream>

#include "etac/eval/Evaluator.h"
#include "etac/ir/Dot.h"
#include "etac/ir/Error.h"
#include "etac/ir/Printer.h"
#include "etac/ir/Verifier.h"

namespace etac {

namespace fs = std::filesystem;

PassRegistry &PassRegistry::get() {
  static PassRegistry *registry = [] {
    auto *r = new PassRegistry();
#define ETAC_PASS(NAME, FACTORY) r->add(NAME, FACTORY);
#include "etac/passes/Passes.def"
#undef ETAC_PASS
    return r;
  }();
  return *registry;
}

void PassRegistry::add(const std::string &name, Factory f) {
  factories_[name] = std::move(f);
}

std::unique_ptr<Pass> PassRegistry::create(const std::string &name) const {
  auto it = factories_.find(name);
  return it == factories_.end() ? nullptr : it->second();
}

std::vector<std::string> PassRegistry::names() const {
  std::vector<std::string> r;
  for (const auto &[n, f] : factories_) r.push_back(n);
  return r;
}

std::vector<std::string> defaultPipeline() {
  return {"canonicalize", "fuse-rmsnorm", "fuse-layernorm", "fuse-gelu",      "fuse-silu",    "fuse-softmax",
          "fuse-linear",  "fuse-swiglu",  "fuse-rope",      "fuse-attention", "canonicalize", "form-blocks"};
}

PassManager::PassManager(PassManagerOptions opts) : opts_(std::move(opts)) {}
PassManager::~PassManager() = default;

void PassManager::addPass(std::unique_ptr<Pass> p) {
  std::set<std::string> have;
  for (const auto &q : passes_)
    for (const auto &e : q->establishes()) have.insert(e);
  for (const auto &r : p->needs())
    check(have.count(r), "pass '", p->name(), "' needs '", r,
          "', which no earlier pass of the pipeline establishes");
  passes_.push_back(std::move(p));
}

void PassManager::addPipeline(const std::vector<std::string> &names) {
  for (const std::string &n : names) {
    std::unique_ptr<Pass> p = PassRegistry::get().create(n);
    if (!p) {
      std::string known;
      for (const auto &k : PassRegistry::get().names()) known += (known.empty() ? "" : ", ") + k;
      fail("unknown pass '", n, "' (passes: ", known, ")");
    }
    addPass(std::move(p));
  }
}

void PassManager::addPipeline(const std::string &text) {
  std::vector<std::string> names;
  std::stringstream ss(text);
  for (std::string item; std::getline(ss, item, ',');) {
    item.erase(0, item.find_first_not_of(" \t"));
    item.erase(item.find_last_not_of(" \t") + 1);
    check(!item.empty(), "empty pass name in pipeline '", text, "'");
    names.push_back(item);
  }
  addPipeline(names);
}

std::vector<std::string> PassManager::passNames() const {
  std::vector<std::string> r;
  for (const auto &p : passes_) r.push_back(p->name());
  return r;
}

namespace {

// Printing for humans: large constants elided.
void printForLog(std::ostream &os, const Graph &g, const std::string &banner) {
  os << "// -----// " << banner << " //----- //\n";
  PrintOptions po;
  po.elideTensorsAbove = 16;
  printGraph(os, g, po);
}

void dump(const std::string &dir, int index, const std::string &what, const Graph &g) {
  char prefix[16];
  std::snprintf(prefix, sizeof prefix, "%02d-", index);
  fs::path base = fs::path(dir) / (prefix + what);
  std::ofstream ir(base.string() + ".etair"), dot(base.string() + ".dot");
  if (!ir || !dot) fail(dir, ": cannot write pass dumps");
  PrintOptions po;
  po.elideTensorsAbove = 16;
  printGraph(ir, g, po);
  printDot(dot, g);
}

}  // namespace

bool PassManager::run(Graph &g) {
  std::ostream &log = opts_.log ? *opts_.log : std::cerr;
#ifndef NDEBUG
  const bool verify = true;
#else
  const bool verify = opts_.verifyEach;
#endif
  if (!opts_.dumpDir.empty()) {
    fs::create_directories(opts_.dumpDir);
    dump(opts_.dumpDir, 0, "input", g);
  }

  std::map<std::string, Tensor> feeds, reference;
  if (opts_.checkNumerics) {
    feeds = randomInputs(g, opts_.dims, /*seed=*/1);
    reference = evaluateGraph(g, feeds);
  }

  struct Timing {
    std::string name;
    double ms;
    size_t opsBefore, opsAfter;
  };
  std::vector<Timing> timings;
  bool anyChange = false;
  for (size_t i = 0; i < passes_.size(); ++i) {
    Pass &p = *passes_[i];
    if (opts_.printBeforeAll || opts_.printBefore.count(p.name()))
      printForLog(log, g, "IR Dump Before " + p.name());
    size_t before = countOps(g, /*nested=*/false, /*countConstants=*/false);
    auto t0 = std::chrono::steady_clock::now();
    bool changed = p.run(g);
    double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    timings.push_back({p.name(), ms, before, countOps(g, /*nested=*/false, /*countConstants=*/false)});
    anyChange |= changed;

    if (verify) {
      std::vector<std::string> problems = verifyGraph(g);
      if (!problems.empty())
        fail("pass '", p.name(), "' produced invalid IR: ", problems[0],
             problems.size() > 1 ? " (and " + std::to_string(problems.size() - 1) + " more)" : "");
    }
    if (opts_.printAfterAll || opts_.printAfter.count(p.name()) || (opts_.printChanged && changed))
      printForLog(log, g, "IR Dump After " + p.name() + (changed ? "" : " (no change)"));
    if (!opts_.dumpDir.empty()) dump(opts_.dumpDir, static_cast<int>(i + 1), p.name(), g);
    if (opts_.checkNumerics && !p.preservesNumerics()) {
      // A pass that changes what the model computes by design (ILSA prunes
      // tokens): later passes are checked against its result.
      reference = evaluateGraph(g, feeds);
    } else if (opts_.checkNumerics) {
      std::map<std::string, Tensor> outs = evaluateGraph(g, feeds);
      for (const auto &[name, want] : reference) {
        auto it = outs.find(name);
        double err = it == outs.end() ? INFINITY : relativeError(it->second, want);
        if (err > opts_.numericsTolerance)
          fail("check-numerics: pass '", p.name(), "' (#", i + 1, " of the pipeline) changed output '", name,
               "': relative error ", err, " > tolerance ", opts_.numericsTolerance);
      }
    }
    if (p.name() == opts_.stopAfter) break;
  }

  if (opts_.timePasses) {
    double total = 0;
    for (const auto &t : timings) total += t.ms;
    log << "===-------------------------------------------------------------------------===\n"
        << "                          ... Pass execution timing report ...\n"
        << "===-------------------------------------------------------------------------===\n"
        << "  Total: " << std::fixed << std::setprecision(1) << total << " ms\n\n"
        << "   Wall (ms)    %    ops before -> after   Name\n";
    for (const auto &t : timings)
      log << std::setw(12) << std::setprecision(2) << t.ms << std::setw(6) << std::setprecision(1)
          << (total > 0 ? 100.0 * t.ms / total : 0.0) << std::setw(12) << t.opsBefore << " -> " << std::left
          << std::setw(8) << t.opsAfter << std::right << "  " << t.name << "\n";
    log << std::defaultfloat;
  }
  return anyChange;
}

}  // namespace etac
