// etac: the compiler driver. Each subcommand is a few lines over the
// libraries; all errors arrive as etac::Error and leave with exit code 1.
#include <llvm/Support/CommandLine.h>
#include <llvm/Support/InitLLVM.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <optional>
#include <set>

#include "Analyze.h"
#include "CheckAccuracy.h"
#include "Stream.h"
#include "TensorIO.h"
#include "etac/codegen/Codegen.h"
#include "etac/codegen/Tune.h"
#include "etac/eval/Evaluator.h"
#include "etac/frontend/OnnxImporter.h"
#include "etac/ir/Error.h"
#include "etac/ir/OpRegistry.h"
#include "etac/ir/Parser.h"
#include "etac/ir/Printer.h"
#include "etac/ir/Verifier.h"
#include "etac/passes/FrameSeparable.h"
#include "etac/passes/IlsaSpec.h"
#include "etac/passes/PassManager.h"
#include "etac/passes/Remarks.h"

namespace cl = llvm::cl;
namespace fs = std::filesystem;
using namespace etac;

namespace {

cl::OptionCategory kCategory("etac options");

cl::SubCommand ImportCmd("import", "Import an ONNX model and print its etac IR");
cl::SubCommand RunCmd("run", "Run a model on .npy inputs and write its outputs as .npy");
cl::SubCommand OpsCmd("ops", "List the ops etac supports, with a one-line summary");
cl::SubCommand CompileCmd(
    "compile",
    "Compile a model to a standalone C++ inference library (OUT/: headers, sources, kernels, CMake)");
cl::SubCommand OptCmd("opt", "Run IR passes on a model or .etair file and print or write the result");
cl::SubCommand AnalyzeCmd("analyze", "Report parameters, FLOPs per op kind and per block, activation sizes");
cl::SubCommand TuneCmd(
    "tune", "Search kernel schedules on this machine; write a schedule database for compile --schedules");

cl::opt<std::string> Model(cl::Positional, cl::desc("<model.onnx|model.etair>"), cl::Required,
                           cl::sub(ImportCmd), cl::sub(RunCmd), cl::sub(CompileCmd), cl::sub(OptCmd),
                           cl::sub(AnalyzeCmd), cl::sub(TuneCmd), cl::cat(kCategory));

cl::opt<std::string> OutputFile("o", cl::desc("Write the IR to <file> (exact: no constant is elided)"),
                                cl::value_desc("file"), cl::sub(ImportCmd), cl::sub(OptCmd),
                                cl::cat(kCategory));
cl::opt<int64_t> ElideAbove("elide-constants",
                            cl::desc("When printing to stdout, elide tensors with more than N elements "
                                     "(-1: print everything)"),
                            cl::init(16), cl::value_desc("N"), cl::sub(ImportCmd), cl::sub(OptCmd),
                            cl::cat(kCategory));
cl::list<std::string> IlsaSpecs(
    "ilsa",
    cl::desc("Insert ILSA token pruning at an LLM layer: layer=L,prune=P[,recycle=R]"
             "[,strategy=ilsa|topk-only|random|per-view|fastv][,seed=N]; repeat for "
             "several layers"),
    cl::value_desc("SPEC"), cl::sub(OptCmd), cl::sub(RunCmd), cl::sub(AnalyzeCmd), cl::sub(CompileCmd),
    cl::sub(TuneCmd), cl::cat(kCategory));
cl::opt<bool> Remarks(
    "remarks",
    cl::desc("After the pipeline, print one 'remark:' line to stderr per Softmax, attention-like "
             "MatMul chain or norm-like subgraph left unfused and per block kind not formed"),
    cl::sub(OptCmd), cl::cat(kCategory));
cl::opt<bool> IlsaKeptOutputs("ilsa-kept-outputs",
                              cl::desc("Add the kept indices of each ILSA layer as graph outputs "
                                       "ilsa_kept_layer<L> (always on for run)"),
                              cl::sub(OptCmd), cl::sub(CompileCmd), cl::cat(kCategory));
cl::list<std::string> Sweep(
    "sweep", cl::desc("Also analyze this ILSA configuration (specs separated by ';'); repeatable"),
    cl::value_desc("SPEC[;SPEC...]"), cl::sub(AnalyzeCmd), cl::cat(kCategory));
cl::opt<bool> Stream("stream",
                     cl::desc("Also report the frame-separable prefix (the per-frame vision encoder) and "
                              "the FLOPs of one streaming tick against a full run"),
                     cl::sub(AnalyzeCmd), cl::cat(kCategory));
cl::opt<bool> Json("json", cl::desc("Print the report as JSON"), cl::sub(AnalyzeCmd), cl::cat(kCategory));
cl::opt<bool> NoExternalData("no-external-data",
                             cl::desc("Do not map external weight files (graph-only analysis)"),
                             cl::sub(ImportCmd), cl::cat(kCategory));

cl::opt<bool> Interpret("interpret", cl::desc("Run with the reference evaluator"), cl::sub(RunCmd),
                        cl::cat(kCategory));
cl::list<std::string> Inputs("input", cl::desc("Bind graph input NAME to the array in FILE.npy"),
                             cl::value_desc("NAME=FILE.npy"), cl::sub(RunCmd), cl::cat(kCategory));
cl::opt<std::string> StreamFrames(
    "stream-frames",
    cl::desc(
        "With --interpret: run the streaming form (per-frame prefix into a ring of F slots, the rest "
        "on the window) on the images of one tick per DIR/*.npy; outputs per tick in OUTPUT_DIR/tick_NNN"),
    cl::value_desc("DIR"), cl::sub(RunCmd), cl::cat(kCategory));
cl::opt<bool> StreamCheck("stream-check",
                          cl::desc("With --stream-frames: also run the whole model on each tick's window "
                                   "and fail if a step differs by more than 1e-6"),
                          cl::sub(RunCmd), cl::cat(kCategory));
cl::opt<bool> StreamDump("stream-dump",
                         cl::desc("With --stream-frames: also write each tick's windows and the new frame's "
                                  "encodings (OUTPUT_DIR/tick_NNN/{window,frame}/)"),
                         cl::sub(RunCmd), cl::cat(kCategory));
cl::opt<std::string> OutputDir("output-dir", cl::desc("Write each output to DIR/<output name>.npy"),
                               cl::value_desc("DIR"), cl::sub(RunCmd), cl::cat(kCategory));

cl::opt<std::string> CompileOut("o", cl::desc("Write the generated library into folder <dir>"),
                                cl::value_desc("dir"), cl::sub(CompileCmd), cl::cat(kCategory));
cl::opt<std::string> LibName(
    "name", cl::desc("Library, namespace and file name of the generated code (default: model)"),
    cl::init("model"), cl::sub(CompileCmd), cl::cat(kCategory));
cl::opt<std::string> Target(
    "target",
    cl::desc("host, x86-64-linux-avx2, x86-64-linux-avx512_skylake, arm-64-linux (default: host); compile: "
             "T1,T2,... compiles every kernel for each target, and the library runs the best the CPU has "
             "(ETAC_VARIANT=NAME forces one)"),
    cl::init("host"), cl::sub(CompileCmd), cl::sub(TuneCmd), cl::cat(kCategory));
cl::opt<std::string> PrecisionOpt(
    "precision",
    cl::desc("fp32 or bf16: the products with constant weights (Linear, SwiGLU) in bf16 with fp32 "
             "accumulation, everything else fp32 (default fp32)"),
    cl::init("fp32"), cl::value_desc("P"), cl::sub(CompileCmd), cl::cat(kCategory));
cl::opt<std::string> CheckAccuracyDir(
    "check-accuracy",
    cl::desc("After compiling, build the library, run it on DIR/<input>.npy (an export's inputs/) and print "
             "each output's max relative error against the fp32 reference evaluator (ILSA: the kept-set "
             "Jaccard index, with --ilsa-kept-outputs)"),
    cl::value_desc("INPUTS_DIR"), cl::sub(CompileCmd), cl::cat(kCategory));
cl::opt<std::string> Schedules(
    "schedules",
    cl::desc("Use the tuned schedules of FILE (written by etac tune); kernels it does not "
             "list keep their defaults"),
    cl::value_desc("FILE"), cl::sub(CompileCmd), cl::cat(kCategory));
cl::opt<std::string> Autoschedule(
    "autoschedule",
    cl::desc("compile: schedule kernels with Halide's autoscheduler NAME instead of by "
             "hand; tune: also time it per kernel (adams2019, mullapudi2016, li2018)"),
    cl::value_desc("NAME"), cl::sub(CompileCmd), cl::sub(TuneCmd), cl::cat(kCategory));
cl::opt<std::string> TuneOut("o", cl::desc("Write the schedule database to <file> (schedules.json)"),
                             cl::value_desc("file"), cl::sub(TuneCmd), cl::cat(kCategory));
cl::opt<double> BudgetSeconds("budget-seconds", cl::desc("Wall-time budget of the search (default 600)"),
                              cl::init(600), cl::value_desc("N"), cl::sub(TuneCmd), cl::cat(kCategory));
cl::list<std::string> MaxDims(
    "max-dim", cl::desc("Largest value of a dynamic dim the library accepts; sizes the arena (default 256)"),
    cl::value_desc("NAME=N"), cl::sub(CompileCmd), cl::cat(kCategory));
cl::opt<bool> EmbedWeights("embed-weights",
                           cl::desc("Compile the weights into the library instead of weights.bin"),
                           cl::sub(CompileCmd), cl::cat(kCategory));
cl::opt<bool> Profile(
    "profile",
    cl::desc("Time every step of run(); the runner prints the top kernels and steps (ms, %, GFLOP/s)"),
    cl::sub(CompileCmd), cl::cat(kCategory));
cl::opt<bool> CompileStream(
    "stream",
    cl::desc("Also generate the streaming API (push_frame/step/reset): the model's frame-separable prefix "
             "encodes each new frame once into a ring of F slots, the rest runs on the window"),
    cl::sub(CompileCmd), cl::cat(kCategory));
cl::opt<std::string> StreamPart(
    "stream-part",
    cl::desc("Compile one part of the model's streaming form (etac/passes/FrameSeparable.h): 'frame' (the "
             "per-frame prefix, for one tick's images) or 'rest' (the rest, on windows of F encodings)"),
    cl::value_desc("frame|rest"), cl::sub(CompileCmd), cl::cat(kCategory));
cl::opt<bool> PlanOnly(
    "plan-only",
    cl::desc("Lower and plan memory only: print the arena and what lacks a kernel; write nothing"),
    cl::sub(CompileCmd), cl::cat(kCategory));
cl::opt<bool> Force("force", cl::desc("Replace an existing OUT that etac did not write"), cl::sub(CompileCmd),
                    cl::cat(kCategory));

// Pass pipeline and pass-level debugging (opt, and later compile/analyze).
cl::OptionCategory kPassCategory("pass options");
#define PASS_SUBS \
  cl::sub(OptCmd), cl::sub(AnalyzeCmd), cl::sub(CompileCmd), cl::sub(TuneCmd), cl::cat(kPassCategory)
cl::opt<std::string> Passes("passes",
                            cl::desc("Comma-separated pass pipeline (default: the default pipeline)"),
                            cl::value_desc("p1,p2,..."), PASS_SUBS);
cl::opt<bool> PrintAfterAll("print-after-all", cl::desc("Print the IR after every pass (to stderr)"),
                            PASS_SUBS);
cl::opt<bool> PrintBeforeAll("print-before-all", cl::desc("Print the IR before every pass"), PASS_SUBS);
cl::list<std::string> PrintBefore("print-before", cl::desc("Print the IR before pass P"), cl::value_desc("P"),
                                  cl::CommaSeparated, PASS_SUBS);
cl::list<std::string> PrintAfter("print-after", cl::desc("Print the IR after pass P"), cl::value_desc("P"),
                                 cl::CommaSeparated, PASS_SUBS);
cl::opt<bool> PrintChanged("print-changed", cl::desc("Print the IR after each pass that changed it"),
                           PASS_SUBS);
cl::opt<std::string> DumpDir("dump-dir", cl::desc("Write NN-<pass>.etair and .dot after every pass into DIR"),
                             cl::value_desc("DIR"), PASS_SUBS);
cl::opt<bool> TimePasses("time-passes", cl::desc("Print a table of wall time per pass"), PASS_SUBS);
cl::opt<bool> VerifyEach("verify-each", cl::desc("Run the verifier after every pass"), PASS_SUBS);
cl::opt<bool> CheckNumerics(
    "check-numerics",
    cl::desc("Evaluate on random inputs before and after every pass; fail at the first "
             "pass whose outputs move by more than the tolerance"),
    PASS_SUBS);
cl::opt<double> NumericsTolerance("numerics-tolerance", cl::desc("Relative tolerance of --check-numerics"),
                                  cl::init(1e-4), PASS_SUBS);
cl::list<std::string> DimValues(
    "dim",
    cl::desc("Value of a symbolic dim (for --check-numerics, analyze, tune's timing "
             "and the autoscheduler's estimates; tune default 64)"),
    cl::value_desc("NAME=N"), PASS_SUBS);
cl::opt<std::string> StopAfter("stop-after", cl::desc("Stop the pipeline after pass P"), cl::value_desc("P"),
                               PASS_SUBS);
#undef PASS_SUBS

std::string checkedAutoscheduler() {
  const std::string &a = Autoschedule;
  if (!a.empty() && a != "adams2019" && a != "mullapudi2016" && a != "li2018")
    fail("--autoschedule '", a, "' is not an autoscheduler (adams2019, mullapudi2016, li2018)");
  return a;
}

bool endsWith(const std::string &s, const std::string &suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::unique_ptr<Graph> loadModel(const std::string &path, bool externalData = true) {
  if (!fs::exists(path)) fail(path, ": no such file");
  if (endsWith(path, ".etair")) {
    auto g = parseGraphFile(path);
    // The verifier's messages name ops, not files: say which file is invalid.
    try {
      verifyOrThrow(*g);
    } catch (const Error &e) {
      fail(path, ": ", e.what());
    }
    return g;
  }
  ImportOptions opts;
  opts.loadExternalData = externalData;
  return importOnnx(path, opts);
}

// Top-level ops, and with the ops of block bodies; constants not counted.
std::pair<size_t, size_t> countOpsBoth(const Graph &g) {
  return {countOps(g, /*nested=*/false, /*countConstants=*/false), countOps(g, /*nested=*/true, false)};
}

SymbolBindings parseDims(const cl::list<std::string> &specs = DimValues, const char *flag = "--dim") {
  SymbolBindings dims;
  for (const std::string &spec : specs) {
    size_t eq = spec.find('=');
    char *end = nullptr;
    long long v = eq == std::string::npos ? -1 : std::strtoll(spec.c_str() + eq + 1, &end, 10);
    if (eq == std::string::npos || eq == 0 || !end || *end || v <= 0)
      fail(flag, " '", spec, "' must have the form NAME=N with N a positive integer");
    dims[spec.substr(0, eq)] = v;
  }
  return dims;
}

void writeIR(const Graph &g, const std::string &path) {
  std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp);
    if (!f) fail(path, ": cannot create file");
    printGraph(f, g);
    if (!f) fail(path, ": write failed");
  }
  fs::rename(tmp, path);
}

// -o FILE: exact IR; else stdout, with large constants elided.
void emitGraph(const Graph &g) {
  if (!OutputFile.empty()) {
    writeIR(g, OutputFile);
    return;
  }
  PrintOptions opts;
  opts.elideTensorsAbove = ElideAbove;
  printGraph(std::cout, g, opts);
}

std::vector<IlsaSpec> parseIlsaSpecs(const std::vector<std::string> &texts) {
  std::vector<IlsaSpec> specs;
  for (const std::string &t : texts) specs.push_back(parseIlsaSpec(t));
  return specs;
}

// The pass pipeline of the command line, then ILSA insertion for `ilsa`.
std::unique_ptr<PassManager> makePassManager(const std::vector<IlsaSpec> &ilsa = {},
                                             bool keptOutputs = false) {
  PassManagerOptions o;
  o.verifyEach = VerifyEach;
  o.printAfterAll = PrintAfterAll;
  o.printBeforeAll = PrintBeforeAll;
  o.printChanged = PrintChanged;
  o.printBefore = {PrintBefore.begin(), PrintBefore.end()};
  o.printAfter = {PrintAfter.begin(), PrintAfter.end()};
  o.dumpDir = DumpDir;
  o.timePasses = TimePasses;
  o.checkNumerics = CheckNumerics;
  o.numericsTolerance = NumericsTolerance;
  o.dims = parseDims();
  o.stopAfter = StopAfter;
  auto pm = std::make_unique<PassManager>(o);
  if (Passes.getNumOccurrences())
    pm->addPipeline(Passes.getValue());
  else
    pm->addPipeline(defaultPipeline());
  for (const std::string &p : PrintBefore)
    check(PassRegistry::get().create(p) != nullptr, "--print-before: unknown pass '", p, "'");
  for (const std::string &p : PrintAfter)
    check(PassRegistry::get().create(p) != nullptr, "--print-after: unknown pass '", p, "'");
  if (!StopAfter.empty()) {
    auto names = pm->passNames();
    check(std::find(names.begin(), names.end(), StopAfter.getValue()) != names.end(), "--stop-after: pass '",
          StopAfter.getValue(), "' is not in the pipeline");
  }
  if (!ilsa.empty()) pm->addPass(createInsertIlsaPass(ilsa, keptOutputs));
  return pm;
}

int runOpt() {
  auto g = loadModel(Model);
  auto pm = makePassManager(parseIlsaSpecs(IlsaSpecs), IlsaKeptOutputs);
  auto [before, beforeNested] = countOpsBoth(*g);
  RemarkSink remarks;
  {
    std::optional<ScopedRemarks> scope;
    if (Remarks) scope.emplace(remarks);
    pm->run(*g);
  }
  if (Remarks)
    for (const Remark &r : missedFusionReport(*g, remarks)) std::cerr << r.line() << "\n";
  auto [after, afterNested] = countOpsBoth(*g);
  std::cerr << "etac opt: " << before << " ops";
  if (beforeNested != before) std::cerr << " (" << beforeNested << " including block bodies)";
  std::cerr << " -> " << after << " ops";
  if (afterNested != after) std::cerr << " (" << afterNested << " including block bodies)";
  std::cerr << " (not counting constants)\n";
  emitGraph(*g);
  return 0;
}

// Symbols of the graph inputs' types that --dim does not give.
std::set<std::string> unboundSymbols(const Graph &g, const SymbolBindings &dims) {
  std::set<std::string> out;
  for (const Value *v : g.inputs)
    for (const Dim &d : v->type.dims)
      for (const auto &[sym, coeff] : d.terms())
        if (!dims.count(sym)) out.insert(sym);
  return out;
}

int runAnalyze() {
  Analysis a{Model, parseDims(), {}, {}};
  // Each configuration starts from a fresh import (weights are not read).
  auto analyze = [&](const std::string &name, const std::vector<IlsaSpec> &ilsa) {
    auto g = loadModel(Model, /*externalData=*/false);
    std::set<std::string> missing = unboundSymbols(*g, a.dims);
    if (!missing.empty())
      fail(Model, ": give a value to symbolic dim '", *missing.begin(), "' with --dim ", *missing.begin(),
           "=N");
    if (a.configs.empty()) a.parameters = countParameters(*g);
    makePassManager(ilsa)->run(*g);
    a.configs.push_back({name, analyzeCost(*g, a.dims), llmSequenceLengths(*g, a.dims), std::nullopt});
    if (Stream) {
      try {
        a.configs.back().stream = streamCost(*g, a.dims);
      } catch (const Error &e) {
        fail(Model, ": --stream: ", e.what());
      }
    }
  };
  analyze("dense", {});
  auto join = [](const std::vector<std::string> &parts) {
    std::string s;
    for (const std::string &p : parts) s += (s.empty() ? "" : "; ") + p;
    return s;
  };
  if (!IlsaSpecs.empty()) analyze(join(IlsaSpecs), parseIlsaSpecs(IlsaSpecs));
  for (const std::string &config : Sweep) {
    std::vector<std::string> parts;
    for (size_t start = 0;;) {
      size_t end = config.find(';', start);
      parts.push_back(config.substr(start, end == std::string::npos ? std::string::npos : end - start));
      if (end == std::string::npos) break;
      start = end + 1;
    }
    analyze(join(parts), parseIlsaSpecs(parts));
  }
  if (Json)
    printAnalysisJson(std::cout, a);
  else
    printAnalysisTable(std::cout, a);
  return 0;
}

int runImport() {
  auto g = loadModel(Model, !NoExternalData);
  emitGraph(*g);
  return 0;
}

int runRun() {
  if (!Interpret)
    fail("compiled execution is not available yet; pass --interpret to use the reference evaluator");
  if (OutputDir.empty()) fail("--output-dir is required");
  auto g = loadModel(Model);
  // With ILSA the graph is optimised first (ILSA is inserted on the optimised
  // graph); the kept indices are written beside the outputs. The streaming
  // form is cut from the optimised graph, its blocks inlined.
  if (!IlsaSpecs.empty() || !StreamFrames.empty()) {
    auto pm = makePassManager(parseIlsaSpecs(IlsaSpecs), /*keptOutputs=*/!IlsaSpecs.empty());
    if (!StreamFrames.empty()) pm->addPass(PassRegistry::get().create("inline-blocks"));
    pm->run(*g);
  }
  if (StreamCheck && StreamFrames.empty()) fail("--stream-check needs --stream-frames");

  std::map<std::string, Tensor> feeds;
  for (const std::string &spec : Inputs) {
    size_t eq = spec.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 == spec.size())
      fail("--input '", spec, "' must have the form NAME=FILE.npy");
    std::string name = spec.substr(0, eq);
    const Value *input = nullptr;
    for (const Value *v : g->inputs)
      if (v->name == name) input = v;
    if (!input) {
      std::string names;
      for (const Value *v : g->inputs) names += (names.empty() ? "" : ", ") + v->name;
      fail("--input '", name, "': the model has no input of that name (inputs: ", names, ")");
    }
    if (feeds.count(name)) fail("--input '", name, "' is given twice");
    std::string file = spec.substr(eq + 1);
    Tensor t = readNpyTensor(file);
    // Element type, rank and fixed dims are checked here, so the message names
    // the file; symbolic dims are bound (and checked across inputs) by the evaluator.
    const TensorType &want = input->type;
    bool fits = t.dtype() == want.dtype && (!want.ranked || want.rank() == t.shape().size());
    for (size_t i = 0; fits && want.ranked && i < want.rank(); ++i)
      fits = !want.dims[i].isConstant() || want.dims[i].value() == t.shape()[i];
    if (!fits) fail(file, ": the array is ", t.type().str(), " but input '", name, "' is ", want.str());
    feeds[name] = t;
  }
  if (!StreamFrames.empty()) {
    StreamRunOptions so;
    so.framesDir = StreamFrames;
    so.outputDir = OutputDir;
    so.feeds = feeds;
    so.check = StreamCheck;
    so.dump = StreamDump;
    try {
      return runStreamInterpreted(*g, so);
    } catch (const Error &e) {
      fail(Model, ": ", e.what());
    }
  }
  for (const Value *v : g->inputs)
    if (!feeds.count(v->name))
      fail("input '", v->name, "' (", v->type.str(), ") is not given; pass --input ", v->name, "=FILE.npy");

  std::map<std::string, Tensor> outs = evaluateGraph(*g, feeds);

  fs::create_directories(OutputDir.getValue());
  for (const Value *v : g->outputs) {
    std::string path = (fs::path(OutputDir.getValue()) / (v->name + ".npy")).string();
    writeNpyTensor(path, outs.at(v->name));
    std::cout << v->name << ": " << outs.at(v->name).type().str() << " -> " << path << "\n";
  }
  return 0;
}

int runCompile() {
  if (CompileOut.empty() && !PlanOnly) fail("-o OUT is required: the folder to write the library into");
  if (!StreamPart.empty() && StreamPart != "frame" && StreamPart != "rest")
    fail("--stream-part '", StreamPart.getValue(), "' is not frame or rest");
  if (CompileStream && !StreamPart.empty()) fail("--stream and --stream-part exclude each other");
  codegen::Precision precision = codegen::parsePrecision(PrecisionOpt);
  const bool checking = !CheckAccuracyDir.empty();
  if (checking && (PlanOnly || !StreamPart.empty()))
    fail("--check-accuracy runs the whole compiled model: not with --plan-only or --stream-part");
  if (checking && !IlsaSpecs.empty() && !IlsaKeptOutputs)
    fail("--check-accuracy with --ilsa needs --ilsa-kept-outputs: the kept sets are compared");
  auto g = loadModel(Model);
  auto pm = makePassManager(parseIlsaSpecs(IlsaSpecs), IlsaKeptOutputs);
  // The lowering preparation, as passes the debugging flags see.
  for (const std::string &n : loweringPipeline()) pm->addPass(PassRegistry::get().create(n));
  pm->run(*g);
  if (!StreamPart.empty()) {
    if (StreamPart != "frame" && StreamPart != "rest")
      fail("--stream-part '", StreamPart.getValue(), "' is not frame or rest");
    FrameSplit split;
    try {
      split = splitFramePrefix(*g);
    } catch (const Error &e) {
      fail(Model, ": --stream-part: ", e.what());
    }
    g = std::move(StreamPart == "frame" ? split.frame : split.rest);
    for (const Value *v : g->inputs)
      std::cerr << "etac compile: stream part input " << v->name << ": " << v->type.str() << "\n";
    for (const Value *v : g->outputs)
      std::cerr << "etac compile: stream part output " << v->name << ": " << v->type.str() << "\n";
  }
  // --check-accuracy: the fp32 reference first, so that bad inputs stop the
  // compile before anything is written.
  std::map<std::string, Tensor> reference;
  if (checking) {
    std::map<std::string, Tensor> feeds = readInputsDir(*g, CheckAccuracyDir);
    reference = evaluateGraph(*g, feeds);
  }
  codegen::CompileOptions o;
  o.name = LibName;
  o.target = Target;
  o.precision = precision;
  o.maxDims = parseDims(MaxDims, "--max-dim");
  o.embedWeights = EmbedWeights;
  o.profile = Profile;
  o.force = Force;
  o.stream = CompileStream;
  o.source = Model;
  o.passes = pm->passNames();
  o.schedules = Schedules;
  o.autoscheduler = checkedAutoscheduler();
  for (const auto &[sym, v] : parseDims()) o.estimateDims[sym] = v;
  auto t0 = std::chrono::steady_clock::now();
  std::map<std::string, int> missing;
  codegen::CompileSummary s =
      PlanOnly ? codegen::planModel(*g, o, &missing) : codegen::compileModel(*g, CompileOut, o);
  double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  auto mib = [](uint64_t b) { return std::to_string(b / 1024) + " KiB"; };
  std::cerr << "etac compile: " << (PlanOnly ? std::string("plan only") : CompileOut.getValue()) << ": "
            << s.kernels << " kernels (" << s.kernelCalls << " calls), " << s.fallbackCalls
            << " runtime fallback calls, " << s.views << " views; arena " << mib(s.arenaBytes) << " for "
            << mib(s.sumBytes) << " of intermediates; "
            << (PlanOnly ? std::string() : "scratch " + mib(s.scratchBytesPerThread) + " per thread; ")
            << "weights " << mib(s.weightBytes) << "; " << std::fixed << std::setprecision(1) << secs
            << " s\n";
  if (s.variants.size() > 1) {
    std::cerr << "etac compile: " << s.variants.size() << " kernel variants, best first:";
    for (const std::string &v : s.variants) std::cerr << " " << v;
    std::cerr << " (the library runs the first the CPU has; ETAC_VARIANT=NAME forces one)\n";
  }
  if (s.unboundedScratchKernels)
    std::cerr
        << "etac compile: warning: the scratch of " << s.unboundedScratchKernels
        << " kernel(s) has no static bound; a run may allocate when their temporaries outgrow the slabs\n";
  if (!Schedules.empty())
    std::cerr << "etac compile: " << s.tunedKernels << " of " << s.kernels
              << " kernels use tuned schedules from " << Schedules << " (the others their defaults)\n";
  if (!o.autoscheduler.empty())
    // Kernels the autoscheduler failed on were warned about and counted out.
    std::cerr << "etac compile: " << s.autoscheduledKernels << " of " << s.kernels << " kernels scheduled by "
              << o.autoscheduler
              << (s.autoscheduledKernels < s.kernels ? " (the others: their default or tuned schedules)" : "")
              << "\n";
  if (PlanOnly && !missing.empty()) {
    std::cerr << "etac compile: no kernel yet for (counted as kernel calls above):";
    for (const auto &[kind, n] : missing) std::cerr << " " << kind << " (" << n << ")";
    std::cerr << "\n";
  }
  if (checking) checkAccuracy(CompileOut, LibName, PrecisionOpt, CheckAccuracyDir, *g, reference);
  return 0;
}

int runTune() {
  if (TuneOut.empty()) fail("-o FILE is required: the schedule database to write (schedules.json)");
  check(BudgetSeconds > 0, "--budget-seconds must be positive");
  std::string autosched = checkedAutoscheduler();
  auto g = loadModel(Model);
  auto pm = makePassManager(parseIlsaSpecs(IlsaSpecs), IlsaKeptOutputs);
  pm->run(*g);
  codegen::TuneOptions o;
  o.target = Target;
  for (const auto &[sym, v] : parseDims()) o.dims[sym] = v;
  o.budgetSeconds = BudgetSeconds;
  o.autoscheduler = autosched;
  codegen::TuneResult r = codegen::tuneModel(*g, o);
  codegen::writeScheduleDatabase(TuneOut, r, o, Model);
  double def = 0, tuned = 0;
  size_t improved = 0;
  for (const codegen::TunedKernel &k : r.kernels) {
    def += k.defaultMs * k.calls;
    tuned += k.tunedMs * k.calls;
    improved += k.tunedMs < k.defaultMs;
  }
  std::cerr << std::fixed << std::setprecision(2) << "etac tune: " << TuneOut.getValue() << ": "
            << r.kernels.size() << " of " << r.totalKernels << " kernels tuned (" << improved
            << " faster than their default"
            << (r.untried ? ", " + std::to_string(r.untried) + " not tried: budget spent" : std::string())
            << (r.withoutKnobs ? ", " + std::to_string(r.withoutKnobs) + " without knobs" : std::string())
            << "); sum over calls " << def << " ms -> " << tuned << " ms; " << std::setprecision(0)
            << r.seconds << " s\n";
  return 0;
}

int runOps() {
  auto &reg = OpRegistry::get();
  for (const std::string &n : reg.names()) {
    const OpDef *d = reg.find(n);
    std::cout << n;
    if (!d->summary.empty()) std::cout << "  " << d->summary;
    std::cout << "\n";
  }
  return 0;
}

}  // namespace

int main(int argc, char **argv) {
  llvm::InitLLVM init(argc, argv);
  cl::HideUnrelatedOptions({&kCategory, &kPassCategory});
  cl::ParseCommandLineOptions(
      argc, argv,
      "etac: an ahead-of-time compiler for ETA-VLA vision-language-action models\n\n"
      "  etac import model.onnx             print the etac IR of an ONNX model\n"
      "  etac run model.onnx --interpret --input images=x.npy ... --output-dir out\n");
  try {
    if (ImportCmd) return runImport();
    if (RunCmd) return runRun();
    if (OpsCmd) return runOps();
    if (OptCmd) return runOpt();
    if (AnalyzeCmd) return runAnalyze();
    if (CompileCmd) return runCompile();
    if (TuneCmd) return runTune();
    cl::PrintHelpMessage();
    return 1;
  } catch (const Error &e) {
    std::cerr << "etac: error: " << e.what() << "\n";
    return 1;
  } catch (const std::exception &e) {
    std::cerr << "etac: internal error: " << e.what() << "\n";
    return 2;
  }
}
