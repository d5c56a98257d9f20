// schedules.json: writing what `etac tune` found and reading it back for
// `etac compile --schedules`; the format is in docs/schedules.md.
#include <llvm/Support/FormatVariadic.h>
#include <llvm/Support/JSON.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "etac/codegen/Tune.h"
#include "etac/ir/Error.h"

namespace fs = std::filesystem;

namespace etac::codegen {

namespace {

constexpr int64_t kFormat = 1;

bool knownAutoscheduler(const std::string &s) {
  return s == "adams2019" || s == "mullapudi2016" || s == "li2018";
}

// Milliseconds rounded to 4 decimals (the timings are not more precise).
llvm::json::Value ms(double v) {
  if (v < 0) return nullptr;
  return std::round(v * 1e4) / 1e4;
}

}  // namespace

void writeScheduleDatabase(const std::string &path, const TuneResult &r, const TuneOptions &opts,
                           const std::string &source) {
  llvm::json::Array kernels;
  double totalDefault = 0, totalTuned = 0;
  for (const TunedKernel &k : r.kernels) {
    llvm::json::Object knobs, candidates;
    for (const Knob &kn : k.knobs) {
      knobs[kn.name] = kn.value;
      llvm::json::Array c;
      for (int v : kn.candidates) c.push_back(v);
      candidates[kn.name] = std::move(c);
    }
    llvm::json::Object e{
        {"key", k.key},
        {"op", k.op},
        {"calls", k.calls},
        {"knobs", std::move(knobs)},
        {"candidates", std::move(candidates)},
        {"default_ms", ms(k.defaultMs)},
        {"tuned_ms", ms(k.tunedMs)},
        {"speedup", k.tunedMs > 0 ? llvm::json::Value(std::round(k.defaultMs / k.tunedMs * 1000) / 1000)
                                  : llvm::json::Value(nullptr)},
        {"trials", k.trials},
        {"schedule", k.schedule}};
    if (!k.autoscheduler.empty()) e["autoscheduler"] = k.autoscheduler;
    if (!opts.autoscheduler.empty()) {
      llvm::json::Object a{{"name", opts.autoscheduler}, {"ms", ms(k.autoMs)}};
      if (!k.autoError.empty()) a["error"] = k.autoError;
      e["autoscheduler_timing"] = std::move(a);
    }
    totalDefault += k.defaultMs * k.calls;
    totalTuned += k.tunedMs * k.calls;
    kernels.push_back(std::move(e));
  }
  llvm::json::Object dims;
  for (const auto &[s, v] : r.dims) dims[s] = v;
  llvm::json::Object root{{"generator", "etac tune"},
                          {"format", kFormat},
                          {"model", source},
                          {"target", r.target},
                          {"dims", std::move(dims)},
                          {"budget_seconds", opts.budgetSeconds},
                          {"seconds", std::round(r.seconds * 10) / 10},
                          {"kernels_in_model", static_cast<int64_t>(r.totalKernels)},
                          {"kernels_untried", static_cast<int64_t>(r.untried)},
                          {"kernels_without_knobs", static_cast<int64_t>(r.withoutKnobs)},
                          {"sum_default_ms", ms(totalDefault)},
                          {"sum_tuned_ms", ms(totalTuned)},
                          {"kernels", std::move(kernels)}};
  std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp);
    if (!f) fail(path, ": cannot create file");
    f << llvm::formatv("{0:2}", llvm::json::Value(std::move(root))).str() << "\n";
    if (!f) fail(path, ": write failed");
  }
  fs::rename(tmp, path);
}

ScheduleDatabase readScheduleDatabase(const std::string &path) {
  std::ifstream f(path);
  if (!f) fail(path, ": cannot read the schedule database (no such file?)");
  std::stringstream ss;
  ss << f.rdbuf();
  llvm::Expected<llvm::json::Value> parsed = llvm::json::parse(ss.str());
  if (!parsed) fail(path, ": not valid JSON: ", llvm::toString(parsed.takeError()));
  const llvm::json::Object *root = parsed->getAsObject();
  if (!root) fail(path, ": the top level must be an object (written by etac tune)");
  llvm::Optional<int64_t> format = root->getInteger("format");
  if (!format || *format != kFormat)
    fail(path, ": \"format\" must be ", kFormat, " (a schedule database written by etac tune)");
  ScheduleDatabase db;
  db.path = path;
  llvm::Optional<llvm::StringRef> target = root->getString("target");
  if (!target || target->empty()) fail(path, ": no \"target\" string");
  db.target = target->str();
  if (!Halide::Target::validate_target_string(db.target))
    fail(path, ": \"target\" '", db.target, "' is not a Halide target string");
  const llvm::json::Array *kernels = root->getArray("kernels");
  if (!kernels) fail(path, ": no \"kernels\" array");
  for (size_t i = 0; i < kernels->size(); ++i) {
    const llvm::json::Object *e = (*kernels)[i].getAsObject();
    if (!e) fail(path, ": kernels[", i, "] is not an object");
    llvm::Optional<llvm::StringRef> key = e->getString("key");
    if (!key || key->empty()) fail(path, ": kernels[", i, "] has no \"key\" string");
    const llvm::json::Object *knobs = e->getObject("knobs");
    if (!knobs) fail(path, ": kernels[", i, "] (", key->str(), ") has no \"knobs\" object");
    TunedSchedule t;
    for (const auto &[name, value] : *knobs) {
      llvm::Optional<int64_t> v = value.getAsInteger();
      // 0 is a value some knobs take (panel_kib: one panel; pad_a: off); the
      // kernel checks each value against its knob's candidates.
      if (!v || *v < 0 || *v > 1 << 20)
        fail(path, ": kernels[", i, "] knob '", name.str(), "' must be an integer from 0 to 1048576");
      t.knobs[name.str()] = static_cast<int>(*v);
    }
    if (const llvm::json::Value *a = e->get("autoscheduler")) {
      llvm::Optional<llvm::StringRef> s = a->getAsString();
      if (!s || !knownAutoscheduler(s->str()))
        fail(path, ": kernels[", i, "] \"autoscheduler\" must be adams2019, mullapudi2016 or li2018");
      t.autoscheduler = s->str();
    }
    if (llvm::Optional<double> d = e->getNumber("default_ms")) t.defaultMs = *d;
    if (llvm::Optional<double> d = e->getNumber("tuned_ms")) t.tunedMs = *d;
    if (!db.kernels.emplace(key->str(), std::move(t)).second)
      fail(path, ": kernel '", key->str(), "' is listed twice");
  }
  return db;
}

}  // namespace etac::codegen
