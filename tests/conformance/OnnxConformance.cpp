// ONNX conformance runner: imports every ONNX backend node test shipped by
// libonnx-testdata, evaluates it with the reference evaluator on each stored
// test_data_set_*, and compares with the stored outputs (rtol 1e-3, atol 1e-7:
// the tolerances of ONNX's own backend test runner).
//
// A test is in scope when etac's registry supports every op it uses; the
// others are reported as skipped. In-scope failures must be listed in the
// expected-failures file (one test name per line, '#' comments); any other
// failure, and any listed test that now passes, fails the run.
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <regex>
#include <set>

#include "etac/eval/Evaluator.h"
#include "etac/frontend/OnnxImporter.h"
#include "etac/ir/Error.h"

namespace fs = std::filesystem;
using namespace etac;

namespace {

enum class Outcome { Pass, Fail, Skip };

std::string compare(const Tensor &got, const Tensor &want, double rtol, double atol) {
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

Tensor asBf16(const Tensor &bits) {
  Tensor t(DType::BF16, bits.shape());
  std::memcpy(t.raw(), bits.raw(), bits.nbytes());
  return t;
}

// Runs one test directory; `why` says what failed or why it was skipped.
Outcome runTest(const fs::path &dir, std::string &why) {
  std::unique_ptr<Graph> g;
  try {
    g = importOnnx((dir / "model.onnx").string());
  } catch (const Error &e) {
    why = e.what();
    return why.find("unsupported op") != std::string::npos ? Outcome::Skip : Outcome::Fail;
  }
  std::vector<fs::path> sets;
  for (const auto &e : fs::directory_iterator(dir))
    if (e.is_directory() && e.path().filename().string().rfind("test_data_set_", 0) == 0) sets.push_back(e.path());
  std::sort(sets.begin(), sets.end());
  if (sets.empty()) {
    why = "no test_data_set_*";
    return Outcome::Fail;
  }
  try {
    for (const fs::path &set : sets) {
      std::map<std::string, Tensor> feeds;
      for (size_t i = 0; i < g->inputs.size(); ++i) {
        fs::path p = set / ("input_" + std::to_string(i) + ".pb");
        if (!fs::exists(p)) continue;  // optional input left out
        Tensor t = readOnnxTensorFile(p.string());
        // ONNX 1.12's test data stores bfloat16 arrays as uint16 bit patterns.
        if (g->inputs[i]->type.dtype == DType::BF16 && t.dtype() == DType::U16) t = asBf16(t);
        feeds[g->inputs[i]->name] = t;
      }
      auto outs = evaluateGraph(*g, feeds);
      for (size_t i = 0; i < g->outputs.size(); ++i) {
        fs::path p = set / ("output_" + std::to_string(i) + ".pb");
        if (!fs::exists(p)) continue;
        Tensor want = readOnnxTensorFile(p.string());
        if (g->outputs[i]->type.dtype == DType::BF16 && want.dtype() == DType::U16) want = asBf16(want);
        std::string diff = compare(outs.at(g->outputs[i]->name), want, 1e-3, 1e-7);
        if (!diff.empty()) {
          why = set.filename().string() + ": output '" + g->outputs[i]->name + "': " + diff;
          return Outcome::Fail;
        }
      }
    }
  } catch (const Error &e) {
    why = e.what();
    return Outcome::Fail;
  }
  return Outcome::Pass;
}

std::set<std::string> readList(const std::string &path) {
  std::set<std::string> names;
  std::ifstream f(path);
  if (!f) fail(path, ": cannot open expected-failures file");
  for (std::string line; std::getline(f, line);) {
    line = line.substr(0, line.find('#'));
    line.erase(0, line.find_first_not_of(" \t"));
    line.erase(line.find_last_not_of(" \t\r") + 1);
    if (!line.empty()) names.insert(line);
  }
  return names;
}

void usage() {
  std::cerr << "usage: onnx_conformance [--data DIR] [--expected-failures FILE] [--filter REGEX] [-v]\n"
               "  --data DIR               node test folder (default /usr/share/libonnx-testdata/data/node)\n"
               "  --expected-failures FILE known failures; others fail the run\n"
               "  --filter REGEX           only tests whose name matches\n"
               "  -v                       print every test, not just failures\n";
}

}  // namespace

int main(int argc, char **argv) {
  std::string data = "/usr/share/libonnx-testdata/data/node", xfailPath, filter;
  bool verbose = false;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        usage();
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--data") data = next();
    else if (a == "--expected-failures") xfailPath = next();
    else if (a == "--filter") filter = next();
    else if (a == "-v") verbose = true;
    else {
      usage();
      return a == "--help" || a == "-h" ? 0 : 2;
    }
  }
  try {
    std::set<std::string> xfail = xfailPath.empty() ? std::set<std::string>{} : readList(xfailPath);
    if (!fs::is_directory(data)) fail(data, ": no such directory (install libonnx-testdata)");
    std::vector<fs::path> tests;
    for (const auto &e : fs::directory_iterator(data))
      if (e.is_directory()) tests.push_back(e.path());
    std::sort(tests.begin(), tests.end());
    std::regex re(filter.empty() ? ".*" : filter);

    int pass = 0, failCount = 0, skip = 0, xfailed = 0, regressions = 0, xpassed = 0;
    for (const fs::path &t : tests) {
      std::string name = t.filename().string();
      if (!std::regex_search(name, re)) continue;
      std::string why;
      Outcome o = runTest(t, why);
      bool expected = xfail.count(name) != 0;
      if (o == Outcome::Skip) {
        ++skip;
        if (verbose) std::cout << "SKIP  " << name << ": " << why << "\n";
      } else if (o == Outcome::Pass) {
        ++pass;
        if (expected) {
          ++xpassed;
          std::cout << "XPASS " << name << " (listed as an expected failure: remove it from the list)\n";
        } else if (verbose) {
          std::cout << "PASS  " << name << "\n";
        }
      } else {
        ++failCount;
        if (expected) ++xfailed;
        else ++regressions;
        if (verbose || !expected) std::cout << (expected ? "XFAIL " : "FAIL  ") << name << ": " << why << "\n";
      }
    }
    int inScope = pass + failCount;
    std::cout << "conformance: " << inScope << " node tests use only supported ops: " << pass << " pass ("
              << (inScope ? 100.0 * pass / inScope : 0.0) << "%), " << failCount << " fail (" << xfailed
              << " expected); " << skip << " use unsupported ops\n";
    std::cout << "conformance: " << pass << " passed, " << regressions + xpassed << " failed\n";
    return regressions + xpassed == 0 ? 0 : 1;
  } catch (const std::exception &e) {
    std::cerr << "onnx_conformance: error: " << e.what() << "\n";
    return 2;
  }
}
