// etac: the compiler driver. Each subcommand is a few lines over the
// libraries; all errors arrive as etac::Error and leave with exit code 1.
#include <llvm/Support/CommandLine.h>
#include <llvm/Support/InitLLVM.h>

#include <filesystem>
#include <fstream>
#include <iostream>

#include "TensorIO.h"
#include "etac/eval/Evaluator.h"
#include "etac/frontend/OnnxImporter.h"
#include "etac/ir/Error.h"
#include "etac/ir/OpRegistry.h"
#include "etac/ir/Parser.h"
#include "etac/ir/Printer.h"
#include "etac/ir/Verifier.h"

namespace cl = llvm::cl;
namespace fs = std::filesystem;
using namespace etac;

namespace {

cl::OptionCategory kCategory("etac options");

cl::SubCommand ImportCmd("import", "Import an ONNX model and print its etac IR");
cl::SubCommand RunCmd("run", "Run a model on .npy inputs and write its outputs as .npy");
cl::SubCommand OpsCmd("ops", "List the ops etac supports, with a one-line summary");
cl::SubCommand CompileCmd("compile", "Compile a model to a standalone C++ inference library (not yet available)");
cl::SubCommand OptCmd("opt", "Run IR passes on a model or .etair file (not yet available)");
cl::SubCommand AnalyzeCmd("analyze", "Report parameters, FLOPs and activation sizes (not yet available)");
cl::SubCommand TuneCmd("tune", "Search kernel schedules on this machine (not yet available)");

cl::opt<std::string> Model(cl::Positional, cl::desc("<model.onnx|model.etair>"), cl::Required,
                           cl::sub(ImportCmd), cl::sub(RunCmd), cl::sub(CompileCmd), cl::sub(OptCmd),
                           cl::sub(AnalyzeCmd), cl::sub(TuneCmd), cl::cat(kCategory));

cl::opt<std::string> OutputFile("o", cl::desc("Write the IR to <file> (exact: no constant is elided)"),
                                cl::value_desc("file"), cl::sub(ImportCmd), cl::cat(kCategory));
cl::opt<int64_t> ElideAbove("elide-constants",
                            cl::desc("When printing to stdout, elide tensors with more than N elements "
                                     "(-1: print everything)"),
                            cl::init(16), cl::value_desc("N"), cl::sub(ImportCmd), cl::cat(kCategory));
cl::opt<bool> NoExternalData("no-external-data",
                             cl::desc("Do not map external weight files (graph-only analysis)"),
                             cl::sub(ImportCmd), cl::cat(kCategory));

cl::opt<bool> Interpret("interpret", cl::desc("Run with the reference evaluator"), cl::sub(RunCmd),
                        cl::cat(kCategory));
cl::list<std::string> Inputs("input", cl::desc("Bind graph input NAME to the array in FILE.npy"),
                             cl::value_desc("NAME=FILE.npy"), cl::sub(RunCmd), cl::cat(kCategory));
cl::opt<std::string> OutputDir("output-dir", cl::desc("Write each output to DIR/<output name>.npy"),
                               cl::value_desc("DIR"), cl::sub(RunCmd), cl::cat(kCategory));

bool endsWith(const std::string &s, const std::string &suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::unique_ptr<Graph> loadModel(const std::string &path, bool externalData = true) {
  if (!fs::exists(path)) fail(path, ": no such file");
  if (endsWith(path, ".etair")) {
    auto g = parseGraphFile(path);
    verifyOrThrow(*g);
    return g;
  }
  ImportOptions opts;
  opts.loadExternalData = externalData;
  return importOnnx(path, opts);
}

int runImport() {
  auto g = loadModel(Model, !NoExternalData);
  if (!OutputFile.empty()) {
    std::string tmp = OutputFile + ".tmp";
    {
      std::ofstream f(tmp);
      if (!f) fail(OutputFile, ": cannot create file");
      printGraph(f, *g);
      if (!f) fail(OutputFile, ": write failed");
    }
    fs::rename(tmp, OutputFile.getValue());
    return 0;
  }
  PrintOptions opts;
  opts.elideTensorsAbove = ElideAbove;
  printGraph(std::cout, *g, opts);
  return 0;
}

int runRun() {
  if (!Interpret)
    fail("compiled execution is not available yet; pass --interpret to use the reference evaluator");
  if (OutputDir.empty()) fail("--output-dir is required");
  auto g = loadModel(Model);

  std::map<std::string, Tensor> feeds;
  for (const std::string &spec : Inputs) {
    size_t eq = spec.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 == spec.size())
      fail("--input '", spec, "' must have the form NAME=FILE.npy");
    std::string name = spec.substr(0, eq);
    bool known = false;
    for (const Value *v : g->inputs) known |= v->name == name;
    if (!known) {
      std::string names;
      for (const Value *v : g->inputs) names += (names.empty() ? "" : ", ") + v->name;
      fail("--input '", name, "': the model has no input of that name (inputs: ", names, ")");
    }
    if (feeds.count(name)) fail("--input '", name, "' is given twice");
    feeds[name] = readNpyTensor(spec.substr(eq + 1));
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
  cl::HideUnrelatedOptions(kCategory);
  cl::ParseCommandLineOptions(argc, argv,
                              "etac: an ahead-of-time compiler for ETA-VLA vision-language-action models\n\n"
                              "  etac import model.onnx             print the etac IR of an ONNX model\n"
                              "  etac run model.onnx --interpret --input images=x.npy ... --output-dir out\n");
  try {
    if (ImportCmd) return runImport();
    if (RunCmd) return runRun();
    if (OpsCmd) return runOps();
    for (cl::SubCommand *c : {&CompileCmd, &OptCmd, &AnalyzeCmd, &TuneCmd})
      if (*c) fail("'etac ", c->getName().str(), "' is not available yet in this version of etac");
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
