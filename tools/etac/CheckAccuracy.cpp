// See CheckAccuracy.h.
#include "CheckAccuracy.h"

#include <stdlib.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <set>

#include "TensorIO.h"
#include "etac/eval/Evaluator.h"
#include "etac/ir/Error.h"

namespace fs = std::filesystem;

namespace etac {

namespace {

std::string shellQuoted(const std::string &s) {
  std::string r = "'";
  for (char c : s) r += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return r + "'";
}

// The Jaccard index of the kept sets, per row of the last axis; the smallest.
double minJaccard(const Tensor &got, const Tensor &ref) {
  int64_t k = ref.rank() ? ref.dim(ref.rank() - 1) : 1;
  double worst = 1;
  for (int64_t row = 0; k > 0 && row * k < ref.numel(); ++row) {
    std::set<int64_t> a, b, both;
    for (int64_t i = 0; i < k; ++i) {
      a.insert(got.getInt(row * k + i));
      b.insert(ref.getInt(row * k + i));
    }
    for (int64_t x : a)
      if (b.count(x)) both.insert(x);
    size_t unionSize = a.size() + b.size() - both.size();
    worst = std::min(worst, unionSize ? double(both.size()) / double(unionSize) : 1.0);
  }
  return worst;
}

std::string sci(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3e", x);
  return buf;
}

}  // namespace

std::map<std::string, Tensor> readInputsDir(const Graph &g, const std::string &dir) {
  check(fs::is_directory(dir), "--check-accuracy: ", dir, " is not a folder (the inputs/ of an export)");
  std::map<std::string, Tensor> feeds;
  for (const Value *v : g.inputs) {
    std::string file = (fs::path(dir) / (v->name + ".npy")).string();
    check(fs::exists(file), "--check-accuracy: ", file, " does not exist (input '", v->name,
          "' of the model)");
    Tensor t = readNpyTensor(file);
    const TensorType &want = v->type;
    bool fits = t.dtype() == want.dtype && (!want.ranked || want.rank() == t.shape().size());
    for (size_t i = 0; fits && want.ranked && i < want.rank(); ++i)
      fits = !want.dims[i].isConstant() || want.dims[i].value() == t.shape()[i];
    check(fits, file, ": the array is ", t.type().str(), " but input '", v->name, "' is ", want.str());
    feeds[v->name] = t;
  }
  return feeds;
}

AccuracyReport checkAccuracy(const std::string &outDir, const std::string &name, const std::string &precision,
                             const std::string &inputsDir, const Graph &g,
                             const std::map<std::string, Tensor> &reference) {
  fs::path out = fs::absolute(outDir).lexically_normal();
  if (out.filename().empty()) out = out.parent_path();
  std::string pattern = out.string() + ".check-XXXXXX";
  check(mkdtemp(pattern.data()) != nullptr, out.string(), ": cannot create a folder beside it to build in");
  fs::path work = pattern;
  fs::path log = work / "log.txt";
  auto run = [&](const std::string &what, const std::string &cmd) {
    std::string full = cmd + " >>" + shellQuoted(log.string()) + " 2>&1";
    int rc = std::system(full.c_str());
    check(rc == 0, "--check-accuracy: ", what, " failed (see ", log.string(), ")");
  };
  const bool ninja = std::system("command -v ninja >/dev/null 2>&1") == 0;
  run("configuring the library with cmake", "cmake -S " + shellQuoted(out.string()) + " -B " +
                                                shellQuoted((work / "build").string()) +
                                                " -DCMAKE_BUILD_TYPE=Release" + (ninja ? " -G Ninja" : ""));
  run("building the library", "cmake --build " + shellQuoted((work / "build").string()) + " -j 2");
  std::string runner = shellQuoted((work / "build" / (name + "_run")).string());
  for (const Value *v : g.inputs)
    runner += " --input " + shellQuoted(v->name + "=" + (fs::path(inputsDir) / (v->name + ".npy")).string());
  run("running the library", runner + " --output-dir " + shellQuoted((work / "got").string()));

  AccuracyReport r;
  std::cout << "check-accuracy: " << precision << " library vs the fp32 reference evaluator on " << inputsDir
            << ":\n";
  for (const Value *v : g.outputs) {
    Tensor got = readNpyTensor((work / "got" / (v->name + ".npy")).string());
    const Tensor &ref = reference.at(v->name);
    check(got.shape() == ref.shape() && got.dtype() == ref.dtype(), "--check-accuracy: output '", v->name,
          "' is ", got.type().str(), " from the library but ", ref.type().str(), " from the evaluator");
    std::cout << "  " << v->name << ": ";
    if (isFloat(ref.dtype())) {
      double e = relativeError(got, ref);
      double absErr = 0;
      for (int64_t i = 0; i < ref.numel(); ++i)
        absErr = std::max(absErr, std::abs(got.getDouble(i) - ref.getDouble(i)));
      std::cout << "max relative error " << sci(e) << " (max abs " << sci(absErr) << ")\n";
      if (r.worstOutput.empty() || e > r.maxRelError) r.maxRelError = e, r.worstOutput = v->name;
    } else if (v->name.rfind("ilsa_kept_layer", 0) == 0) {
      double j = minJaccard(got, ref);
      char buf[32];
      std::snprintf(buf, sizeof buf, "%.3f", j);
      std::cout << "kept-set Jaccard index " << buf << " (the smallest over the batch rows)\n";
      r.minJaccard = std::min(r.minJaccard, j);
      r.hasKept = true;
    } else {
      int64_t differ = 0;
      for (int64_t i = 0; i < ref.numel(); ++i) differ += got.getInt(i) != ref.getInt(i);
      std::cout << differ << " of " << ref.numel() << " elements differ\n";
    }
  }
  if (!r.worstOutput.empty())
    std::cout << "check-accuracy: max relative error " << sci(r.maxRelError) << " (" << r.worstOutput << ")";
  if (r.hasKept) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.3f", r.minJaccard);
    std::cout << (r.worstOutput.empty() ? "check-accuracy: " : "; ") << "ILSA kept-set Jaccard " << buf;
  }
  std::cout << "\n";
  std::error_code ec;
  fs::remove_all(work, ec);
  return r;
}

}  // namespace etac
