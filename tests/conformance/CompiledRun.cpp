// Compile mode of the ONNX conformance runner; see CompiledRun.h.
#include "CompiledRun.h"

#include <sys/wait.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <set>

#include "etac/codegen/Codegen.h"
#include "etac/codegen/Kernel.h"
#include "etac/ir/Error.h"
#include "etac/ir/Verifier.h"
#include "etac/runtime/Npy.h"

namespace fs = std::filesystem;

namespace etac::conformance {

std::string compareTensors(const Tensor &got, const Tensor &want, double rtol, double atol) {
  if (got.dtype() != want.dtype())
    return std::string("element type ") + dtypeName(got.dtype()) + ", expected " + dtypeName(want.dtype());
  if (got.shape() != want.shape()) return "shape " + got.type().str() + ", expected " + want.type().str();
  bool fp = isFloat(want.dtype());
  for (int64_t i = 0; i < want.numel(); ++i) {
    if (fp) {
      double g = got.getDouble(i), w = want.getDouble(i);
      if (std::isnan(w) && std::isnan(g)) continue;
      if (g == w) continue;  // equal infinities
      if (std::fabs(g - w) <= atol + rtol * std::fabs(w)) continue;
      return "element " + std::to_string(i) + " is " + std::to_string(g) + ", expected " + std::to_string(w);
    }
    if (got.getInt(i) != want.getInt(i))
      return "element " + std::to_string(i) + " is " + std::to_string(got.getInt(i)) + ", expected " +
             std::to_string(want.getInt(i));
  }
  return "";
}

namespace {

bool hasUnknownDims(const Graph &g) {
  bool unknown = false;
  for (const auto &op : g.ops())
    for (const Value *v : op->outputs)
      if (!v->type.ranked)
        unknown = true;
      else
        for (const Dim &d : v->type.dims) unknown = unknown || !d.isConstant();
  return unknown;
}

// Inputs that decide a shape or are read as a compile-time parameter
// (shapes, axes, pads, repeats, Range's bounds, OneHot's depth): in an
// export these are constants. `all`: every integer input (those that reach
// a shape through arithmetic, as a window op's size does).
std::set<const Value *> shapeLikeInputs(const Graph &g, bool all) {
  static const std::map<std::string, std::set<size_t>> slots = {{"Reshape", {1}},
                                                                {"Expand", {1}},
                                                                {"Tile", {1}},
                                                                {"Pad", {1, 3}},
                                                                {"Slice", {1, 2, 3, 4}},
                                                                {"Squeeze", {1}},
                                                                {"Unsqueeze", {1}},
                                                                {"TopK", {1}},
                                                                {"OneHot", {1}},
                                                                {"Split", {1}},
                                                                {"CumSum", {1}},
                                                                {"Range", {0, 1, 2}},
                                                                {"ConstantOfShape", {0}},
                                                                {"ReduceSum", {1}},
                                                                {"ReduceMean", {1}},
                                                                {"ReduceMax", {1}},
                                                                {"ReduceMin", {1}},
                                                                {"ReduceProd", {1}},
                                                                {"ReduceL1", {1}},
                                                                {"ReduceL2", {1}},
                                                                {"ReduceSumSquare", {1}},
                                                                {"ReduceLogSum", {1}},
                                                                {"ReduceLogSumExp", {1}},
                                                                {"Resize", {1, 2, 3}},
                                                                {"Trilu", {1}}};
  std::set<const Value *> r;
  for (const Value *v : g.inputs)
    if (all && !isFloat(v->type.dtype) && v->type.dtype != DType::Bool) r.insert(v);
  for (const auto &op : g.ops()) {
    auto it = slots.find(op->kind);
    if (it == slots.end()) continue;
    for (size_t i : it->second)
      if (op->input(i) && g.isGraphInput(op->input(i))) r.insert(op->input(i));
  }
  return r;
}

const Op *firstOp(const Graph &g) {
  return g.ops().empty() ? nullptr : g.ops().front().get();
}

// Lowers a copy of the case's graph without compiling anything: the reason
// it cannot compile, or "".
std::string precheck(const Graph &g) {
  std::unique_ptr<Graph> copy = cloneGraph(g);
  codegen::CompileOptions o;
  o.progress = false;
  std::map<std::string, int> missing;
  try {
    codegen::planModel(*copy, o, &missing);
  } catch (const Error &e) {
    return e.what();
  }
  if (missing.empty()) return "";
  std::string why;
  for (const auto &op : copy->ops())
    if (missing.count(op->kind)) {
      why = codegen::whyNoKernel(*op, codegen::KernelOptions{});
      why = "no kernel or runtime fallback for " + op->describe() + ": " + (why.empty() ? "no kernel" : why);
      break;
    }
  return why;
}

}  // namespace

void prepareCase(CompileCase &c, const Graph &imported, const std::vector<const Tensor *> &feeds) {
  c.graph = cloneGraph(imported);
  Graph &g = *c.graph;
  for (size_t i = 0; i < g.inputs.size(); ++i)
    if (!feeds[i]) {
      c.error = "input '" + g.inputs[i]->name + "' is left out (an optional input a library cannot omit)";
      return;
    }
  try {
    // The data's shapes, so that every case is static (and symbol names of
    // different tests never meet in one library).
    for (size_t i = 0; i < g.inputs.size(); ++i) g.inputs[i]->type = feeds[i]->type();
    inferGraphTypes(g);
    std::vector<const Tensor *> kept(feeds.begin(), feeds.end());
    // Parameters first, then every integer input, while the graph has
    // unknown dims or does not lower.
    for (int stage = 0; stage < 2 && (hasUnknownDims(g) || !precheck(g).empty()); ++stage) {
      std::set<const Value *> fold = shapeLikeInputs(g, stage == 1);
      if (fold.empty()) continue;
      std::vector<Value *> inputs;
      std::vector<const Tensor *> still;
      for (size_t i = 0; i < g.inputs.size(); ++i) {
        Value *in = g.inputs[i];
        if (!fold.count(in)) {
          inputs.push_back(in);
          still.push_back(kept[i]);
          continue;
        }
        Op *k = g.addOp("Constant", {}, {{"value", *kept[i]}}, {{in->name + ".const", in->type}}, firstOp(g));
        g.replaceAllUsesWith(in, k->output());
      }
      c.specialized = true;
      g.inputs = inputs;
      kept = still;
      inferGraphTypes(g);
    }
    for (const Tensor *t : kept) c.feeds.push_back(*t);
  } catch (const Error &e) {
    c.error = std::string("cannot specialise the graph to its data: ") + e.what();
    return;
  }
  c.error = precheck(g);
}

namespace {

const char *npyDescr(DType t) {
  switch (t) {
    case DType::F32:
      return "<f4";
    case DType::F64:
      return "<f8";
    case DType::F16:
      return "<f2";
    case DType::I8:
      return "|i1";
    case DType::I16:
      return "<i2";
    case DType::I32:
      return "<i4";
    case DType::I64:
      return "<i8";
    case DType::U8:
      return "|u1";
    case DType::U16:
      return "<u2";
    case DType::U32:
      return "<u4";
    case DType::U64:
      return "<u8";
    case DType::Bool:
      return "|b1";
    default:
      return nullptr;
  }
}

void writeTensor(const std::string &path, const Tensor &t) {
  rt::NpyArray a;
  const char *d = npyDescr(t.dtype());
  check(d != nullptr, "no .npy type for ", dtypeName(t.dtype()));
  a.descr = d;
  a.shape = t.shape();
  const auto *p = static_cast<const unsigned char *>(t.raw());
  a.data.assign(p, p + t.nbytes());
  std::string err = rt::writeNpy(path, a);
  check(err.empty(), err);
}

Tensor readTensor(const std::string &path, DType dtype) {
  rt::NpyArray a;
  std::string err = rt::readNpy(path, a);
  check(err.empty(), err);
  check(a.descr == npyDescr(dtype), path, ": element type ", a.descr, ", expected ", npyDescr(dtype));
  Tensor t(dtype, a.shape);
  check(t.nbytes() == a.data.size(), path, ": ", a.data.size(), " bytes for ", t.type().str());
  if (t.nbytes()) std::memcpy(t.raw(), a.data.data(), t.nbytes());
  return t;
}

// Runs a shell command with its output in `log`; "" or the last lines of the log.
std::string runLogged(const std::string &cmd, const std::string &log) {
  int rc = std::system((cmd + " > " + log + " 2>&1").c_str());
  if (rc == 0) return "";
  std::ifstream f(log);
  std::vector<std::string> lines;
  for (std::string l; std::getline(f, l);) lines.push_back(l);
  std::string tail;
  for (size_t i = lines.size() > 3 ? lines.size() - 3 : 0; i < lines.size(); ++i)
    tail += (tail.empty() ? "" : " | ") + lines[i];
  return "exit " + std::to_string(WIFEXITED(rc) ? WEXITSTATUS(rc) : rc) + ": " + tail;
}

// The prefix of case i's values in the merged graph.
std::string prefix(size_t i) {
  return "c" + std::to_string(i) + "_";
}

// One library for all of `cases`: "" if it was compiled, built and run (the
// cases' outputs are then compared one by one), else what failed.
std::string runBatch(const std::vector<CompileCase *> &cases, const fs::path &dir, double rtol, double atol,
                     std::string &timing) {
  fs::remove_all(dir);
  fs::create_directories(dir / "in");
  Graph merged;
  merged.name = "conformance";
  std::vector<std::vector<Value *>> outs(cases.size());
  std::string runArgs;
  for (size_t i = 0; i < cases.size(); ++i) {
    const Graph &g = *cases[i]->graph;
    ValueMap map;
    for (size_t j = 0; j < g.inputs.size(); ++j) {
      std::string name = prefix(i) + "in" + std::to_string(j);
      map[g.inputs[j]] = merged.addInput(name, g.inputs[j]->type);
      std::string path = (dir / "in" / (name + ".npy")).string();
      writeTensor(path, cases[i]->feeds[j]);
      runArgs += " --input " + name + "=" + path;
    }
    // Every value prefixed, so that a failure message names its case.
    for (const auto &op : g.ops())
      for (Value *r : cloneOp(merged, *op, map)->outputs) merged.rename(r, prefix(i) + r->name);
    for (size_t j = 0; j < g.outputs.size(); ++j) {
      Value *v = map.at(g.outputs[j]);
      std::string name = prefix(i) + "out" + std::to_string(j);
      bool taken = merged.isGraphInput(v) || merged.isGraphOutput(v) ||
                   (v->producer && v->producer->kind == "Constant");
      if (taken)
        v = merged.addOp("Identity", {v}, {}, {{name, v->type}})->output();
      else
        check(merged.rename(v, name), "internal: name ", name, " taken");
      merged.outputs.push_back(v);
      outs[i].push_back(v);
    }
  }
  codegen::CompileOptions o;
  o.name = "conformance";
  o.progress = false;
  o.force = true;
  fs::path lib = dir / "lib";
  auto t0 = std::chrono::steady_clock::now();
  auto lap = [&t0] {
    auto t1 = std::chrono::steady_clock::now();
    int s = int(std::chrono::duration<double>(t1 - t0).count());
    t0 = t1;
    return std::to_string(s) + " s";
  };
  try {
    codegen::compileModel(merged, lib.string(), o);
  } catch (const std::exception &e) {
    return std::string("etac compile: ") + e.what();
  }
  timing = "etac compile " + lap();
  fs::path build = dir / "build";
  if (std::string e = runLogged("cmake -S " + lib.string() + " -B " + build.string() +
                                    " -G Ninja -DCMAKE_BUILD_TYPE= -DCMAKE_CXX_FLAGS=-O0",
                                (dir / "configure.log").string());
      !e.empty())
    return "cmake configure: " + e;
  timing += ", configure " + lap();
  if (std::string e = runLogged("cmake --build " + build.string() + " -j 2", (dir / "build.log").string());
      !e.empty())
    return "build: " + e;
  timing += ", build " + lap();
  fs::path outDir = dir / "out";
  if (std::string e = runLogged(
          (build / "conformance_run").string() + runArgs + " --threads 1 --output-dir " + outDir.string(),
          (dir / "run.log").string());
      !e.empty())
    return "run: " + e;
  timing += ", run " + lap();
  for (size_t i = 0; i < cases.size(); ++i)
    for (size_t j = 0; j < outs[i].size(); ++j) {
      if (!cases[i]->expected.at(j)) continue;  // no stored output
      const Tensor &want = *cases[i]->expected[j];
      try {
        Tensor got = readTensor((outDir / (outs[i][j]->name + ".npy")).string(), outs[i][j]->type.dtype);
        std::string diff = compareTensors(got, want, rtol, atol);
        if (!diff.empty() && cases[i]->error.empty())
          cases[i]->error = "output " + std::to_string(j) + ": " + diff;
      } catch (const Error &e) {
        cases[i]->error = e.what();
      }
    }
  return "";
}

// The case a failure message names (its values are prefixed c<i>_), or -1.
int namedCase(const std::string &msg, size_t n) {
  for (size_t at = 0; (at = msg.find("%c", at)) != std::string::npos; ++at) {
    size_t end = at + 2;
    while (end < msg.size() && std::isdigit(static_cast<unsigned char>(msg[end]))) ++end;
    if (end == at + 2 || end >= msg.size() || msg[end] != '_') continue;
    size_t i = std::stoul(msg.substr(at + 2, end - at - 2));
    if (i < n) return static_cast<int>(i);
  }
  return -1;
}

// Runs the batch; a failure that names its case fails that case alone and
// the rest runs again; any other failure splits the batch in halves.
void runSplitting(std::vector<CompileCase *> cases, const fs::path &dir, double rtol, double atol,
                  bool progress, int depth) {
  while (!cases.empty()) {
    auto t0 = std::chrono::steady_clock::now();
    std::string timing;
    std::string e = runBatch(cases, dir, rtol, atol, timing);
    double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (progress)
      std::cerr << "conformance: " << std::string(2 * depth, ' ') << "batch of " << cases.size()
                << " cases: " << (e.empty() ? "ran" : "failed (" + e.substr(0, 300) + ")") << " in "
                << int(secs) << " s (" << timing << ")\n";
    if (e.empty()) return;
    if (cases.size() == 1) {
      cases[0]->error = e;
      return;
    }
    if (int i = namedCase(e, cases.size()); i >= 0) {
      cases[i]->error = e;
      cases.erase(cases.begin() + i);
      continue;
    }
    size_t half = cases.size() / 2;
    runSplitting({cases.begin(), cases.begin() + half}, dir, rtol, atol, progress, depth + 1);
    runSplitting({cases.begin() + half, cases.end()}, dir, rtol, atol, progress, depth + 1);
    return;
  }
}

}  // namespace

void runCompiledCases(std::vector<CompileCase *> &cases, const std::string &workDir, size_t batch,
                      double rtol, double atol, bool progress) {
  std::vector<CompileCase *> ready;
  for (CompileCase *c : cases)
    if (c->error.empty()) ready.push_back(c);
  for (size_t at = 0; at < ready.size(); at += batch) {
    std::vector<CompileCase *> part(ready.begin() + at, ready.begin() + std::min(ready.size(), at + batch));
    runSplitting(part, fs::path(workDir) / ("batch" + std::to_string(at / batch)), rtol, atol, progress, 0);
  }
}

}  // namespace etac::conformance
