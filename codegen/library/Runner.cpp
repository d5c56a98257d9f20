// NAME_run: runs a generated model on .npy inputs.
//   NAME_run --input NAME=FILE.npy ... --output-dir DIR [--repeat N] [--warmup W] [--threads K]
//            [--weights FILE] [--profile-top N]
// runs W untimed warm-up runs (default 0), then N timed ones (default 1);
// writes DIR/<output name>.npy and prints `median_ms: <value>` over the timed
// runs (the mean of the two middle values for an even N);
// a library compiled with --profile then prints its profile (the N top
// kernels and steps, --profile-top N, default 10).
//
// A library compiled with --stream also takes --stream-frames DIR: the
// images input is then not given; each DIR/*.npy (in name order) is one
// tick's images, pushed with push_frame() before a step() on the other
// inputs; outputs go to OUTPUT_DIR/tick_NNN/, and `median_tick_ms:` is the
// median push_frame + step over the ticks.
//
// A library compiled for several targets prints `variant: NAME` first: the
// kernels the CPU runs (ETAC_VARIANT=NAME forces one; see CpuFeatures.inc).
//
// The same file for every model: etac writes it into OUT/src/etac_lib/ beside
// etac_model.h, which names the model (namespace etac_model, ETAC_MODEL_NAME,
// ETAC_MODEL_EMBEDDED_WEIGHTS); the library's CMakeLists defines the default
// weights file, ETAC_DEFAULT_WEIGHTS.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "etac/runtime/Npy.h"
#include "etac_model.h"

#ifndef ETAC_DEFAULT_WEIGHTS
#define ETAC_DEFAULT_WEIGHTS "weights.bin"
#endif

namespace {

using etac_model::DType;

struct Descr {
  const char *npy;
  DType dtype;
};
const Descr kDescrs[] = {
    {"<f4", DType::f32}, {"<f8", DType::f64}, {"<f2", DType::f16}, {"|i1", DType::i8},
    {"<i2", DType::i16}, {"<i4", DType::i32}, {"<i8", DType::i64}, {"|u1", DType::u8},
    {"<u2", DType::u16}, {"<u4", DType::u32}, {"<u8", DType::u64}, {"|b1", DType::boolean},
};

int die(const std::string &msg) {
  std::fprintf(stderr, "%s_run: error: %s\n", ETAC_MODEL_NAME, msg.c_str());
  return 1;
}

// A positive count, or 0 when `s` is not one.
int positive(const std::string &s) {
  char *end = nullptr;
  long v = std::strtol(s.c_str(), &end, 10);
  return !s.empty() && *end == 0 && v > 0 && v <= 1000000 ? int(v) : 0;
}

}  // namespace

int main(int argc, char **argv) {
  using etac_model::Model;
  std::vector<etac::rt::NpyArray> arrays(etac_model::kNumInputs);
  std::vector<bool> given(etac_model::kNumInputs, false);
  std::string outDir, weights = ETAC_DEFAULT_WEIGHTS, framesDir;
  int repeat = 1, warmup = 0, threads = 0, profileTop = 10;
  const std::string usage = std::string("usage: ") + ETAC_MODEL_NAME +
                            "_run --input NAME=FILE.npy ... --output-dir DIR [--repeat N] [--warmup W] "
                            "[--threads K] [--weights FILE] [--profile-top N] [--stream-frames DIR]";
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a != "--input" && a != "--output-dir" && a != "--repeat" && a != "--warmup" && a != "--threads" &&
        a != "--weights" && a != "--profile-top" && a != "--stream-frames")
      return die("unknown argument '" + a + "' (" + usage + ")");
    if (i + 1 >= argc) return die(a + " needs a value (" + usage + ")");
    std::string v = argv[++i];
    if (a == "--input") {
      size_t eq = v.find('=');
      if (eq == std::string::npos) return die("--input '" + v + "' must have the form NAME=FILE.npy");
      int k = Model::input_index(v.substr(0, eq).c_str());
      if (k < 0) return die("the model has no input '" + v.substr(0, eq) + "'");
      std::string err = etac::rt::readNpy(v.substr(eq + 1), arrays[k]);
      if (!err.empty()) return die(err);
      given[k] = true;
    } else if (a == "--output-dir") {
      outDir = v;
    } else if (a == "--stream-frames") {
      framesDir = v;
    } else if (a == "--weights") {
      weights = v;
    } else if (a == "--warmup") {
      warmup = v == "0" ? 0 : positive(v);
      if (v != "0" && !warmup) return die("--warmup '" + v + "' must be a count");
    } else {
      int n = positive(v);
      if (!n) return die(a + " '" + v + "' must be a positive integer");
      (a == "--repeat" ? repeat : a == "--threads" ? threads : profileTop) = n;
    }
  }
  etac_model::Inputs in;
  for (int k = 0; k < etac_model::kNumInputs; ++k) {
    const etac_model::TensorInfo &info = Model::input_info(k);
#if ETAC_MODEL_STREAM
    if (!framesDir.empty() && k == Model::kStreamImagesInput) continue;
#endif
    if (!given[k]) return die(std::string("input '") + info.name + "' " + info.shape + " is not given");
    const etac::rt::NpyArray &a = arrays[k];
    const Descr *d = nullptr;
    for (const Descr &x : kDescrs)
      if (a.descr == x.npy) d = &x;
    if (!d) return die(std::string("input '") + info.name + "': unsupported dtype " + a.descr);
    if (a.shape.size() > 8) return die(std::string("input '") + info.name + "': rank above 8");
    in.t[k].data = a.data.data();
    in.t[k].dtype = d->dtype;
    in.t[k].rank = int(a.shape.size());
    in.t[k].bytes = a.data.size();
    for (size_t i = 0; i < a.shape.size(); ++i) in.t[k].shape[i] = a.shape[i];
  }
#if ETAC_MODEL_EMBEDDED_WEIGHTS
  Model m;  // the embedded weights; --weights is ignored
  (void)weights;
#else
  Model m(weights);
#endif
  if (!m.status()) return die(m.status().message);
  // Which kernels run, when the library has several (etac compile --target A,B).
  if (Model::kNumVariants > 1) std::printf("variant: %s\n", m.variant());
  if (threads > 0) m.set_num_threads(threads);
  etac_model::Outputs out;
  // Writes every output of `out` into `dir`.
  auto writeOutputs = [&](const std::string &dir) -> std::string {
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec) return dir + ": cannot create the folder";
    for (int j = 0; j < etac_model::kNumOutputs; ++j) {
      const etac_model::Tensor &t = out.t[j];
      etac::rt::NpyArray a;
      for (const Descr &x : kDescrs)
        if (x.dtype == t.dtype) a.descr = x.npy;
      size_t n = etac::rt::npyElementSize(a.descr);
      for (int i = 0; i < t.rank; ++i) {
        a.shape.push_back(t.shape[i]);
        n *= size_t(t.shape[i]);
      }
      const unsigned char *p = static_cast<const unsigned char *>(t.data);
      a.data.assign(p, p + n);
      std::string err = etac::rt::writeNpy(dir + "/" + Model::output_info(j).name + ".npy", a);
      if (!err.empty()) return err;
    }
    return "";
  };
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    size_t h = v.size() / 2;
    return v.empty() ? 0.0 : v.size() % 2 ? v[h] : (v[h - 1] + v[h]) / 2;
  };
  if (!framesDir.empty()) {
#if ETAC_MODEL_STREAM
    std::vector<std::string> ticks;
    std::error_code ec;
    for (const auto &e : std::filesystem::directory_iterator(framesDir, ec))
      if (e.path().extension() == ".npy") ticks.push_back(e.path().string());
    if (ec) return die(framesDir + ": cannot read the folder");
    if (ticks.empty()) return die(framesDir + ": no .npy files");
    std::sort(ticks.begin(), ticks.end());
    std::vector<double> tickMs;
    for (size_t t = 0; t < ticks.size(); ++t) {
      etac::rt::NpyArray a;
      std::string err = etac::rt::readNpy(ticks[t], a);
      if (!err.empty()) return die(err);
      if (a.descr != "<f4" || a.shape.size() > 8)
        return die(ticks[t] + ": images must be float32 of rank <= 8");
      etac_model::Tensor images;
      images.data = a.data.data();
      images.dtype = DType::f32;
      images.rank = int(a.shape.size());
      images.bytes = a.data.size();
      for (size_t i = 0; i < a.shape.size(); ++i) images.shape[i] = a.shape[i];
      auto t0 = std::chrono::steady_clock::now();
      etac_model::Status s = m.push_frame(images);
      if (s) s = m.step(in, out);
      auto t1 = std::chrono::steady_clock::now();
      if (!s) return die(ticks[t] + ": " + s.message);
      tickMs.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
      char name[32];
      std::snprintf(name, sizeof name, "/tick_%03zu", t);
      if (!outDir.empty())
        if (std::string e = writeOutputs(outDir + name); !e.empty()) return die(e);
    }
    std::printf("ticks: %zu\nmedian_tick_ms: %.3f\n", ticks.size(), median(tickMs));
    return 0;
#else
    return die("--stream-frames: this library was compiled without --stream");
#endif
  }
  for (int r = 0; r < warmup; ++r) {
    etac_model::Status s = m.run(in, out);
    if (!s) return die(s.message);
  }
  if (warmup > 0) m.reset_profile();
  std::vector<double> ms;
  for (int r = 0; r < repeat; ++r) {
    auto t0 = std::chrono::steady_clock::now();
    etac_model::Status s = m.run(in, out);
    auto t1 = std::chrono::steady_clock::now();
    if (!s) return die(s.message);
    ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    // --profile without warm-up: the first run (page faults, cold caches) is
    // left out of the profile when there are more.
    if (r == 0 && repeat > 1 && warmup == 0) m.reset_profile();
  }
  if (!outDir.empty())
    if (std::string e = writeOutputs(outDir); !e.empty()) return die(e);
  std::printf("median_ms: %.3f\n", median(ms));
  if (Model::kProfiled) std::printf("%s", m.profile_report(profileTop).c_str());
  return 0;
}
