// driving_loop: the deployment loop of a driving stack over the generated
// `tiny` library, compiled with `etac compile --stream`. At every camera tick
// it pushes the newest frame (push_frame encodes its camera images once and
// keeps the encodings in the library's ring of the last F frames) and runs
// the rest of the model on the window (step). For comparison it also calls
// run() on the same window of images, built here from the last F frames: the
// per-tick saving is the vision encoder's work on the F - 1 older frames.
// Every step() must match run() on its window (within 1e-6 of max |run()|); exit 1 otherwise.
//   driving_loop [TICKS] [INSTRUCTION]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "tiny.h"

namespace {

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// The mean of the two middle values for an even count, as every benchmark here.
double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  size_t h = v.size() / 2;
  return v.size() % 2 ? v[h] : (v[h - 1] + v[h]) / 2;
}

int fail(const char *what, const tiny::Status &s) {
  std::fprintf(stderr, "driving_loop: %s: %s\n", what, s.message.c_str());
  return 1;
}

// The bytes of a tensor (the element sizes by DType: f32, f64, f16, ...).
size_t bytesOf(const tiny::Tensor &t) {
  static const size_t elem[] = {4, 8, 2, 2, 1, 2, 4, 8, 1, 2, 4, 8, 1};
  size_t n = elem[int(t.dtype)];
  for (int a = 0; a < t.rank; ++a) n *= size_t(t.shape[a]);
  return n;
}

// The largest difference of `got` from `want` relative to max |want| (f32),
// or 0 / 1 for equal / different bytes (integer outputs).
double difference(const tiny::Tensor &got, const tiny::Tensor &want) {
  size_t bytes = bytesOf(want);
  if (want.dtype != tiny::DType::f32) return std::memcmp(got.data, want.data, bytes) == 0 ? 0 : 1;
  const float *g = static_cast<const float *>(got.data), *w = static_cast<const float *>(want.data);
  double err = 0, scale = 1e-30;
  for (size_t i = 0; i < bytes / 4; ++i) {
    double d = std::fabs(double(g[i]) - double(w[i]));
    if (!(d <= err)) err = d;  // a NaN difference is kept (std::max would drop it)
    scale = std::max(scale, double(std::fabs(w[i])));
  }
  return std::isnan(err) ? 1 : err / scale;
}

}  // namespace

int main(int argc, char **argv) {
  const int ticks = argc > 1 ? std::atoi(argv[1]) : 20;
  const std::string instruction =
      argc > 2 ? argv[2] : "keep the lane, then yield to the cyclist on the right";
  if (ticks < 1) return std::fprintf(stderr, "driving_loop: TICKS must be >= 1\n"), 1;
  tiny::Model model(TINY_WEIGHTS);
  if (!model.status()) return fail("loading the model", model.status());
  const int F = tiny::Model::kStreamFrames, images = tiny::Model::kStreamImagesInput;
  const int text = tiny::Model::input_index("text_ids");

  // The window's shape, [1, F, cameras, 3, H, W] (static in tiny); one tick's
  // frame is the same with a frame axis of 1, and a window is F of them.
  const tiny::TensorInfo &info = tiny::Model::input_info(images);
  std::vector<int64_t> dims;
  for (const char *p = info.shape; *p == '[' || *p == ',';) {
    char *end;
    dims.push_back(std::strtoll(p + 1, &end, 10));
    p = end;
  }
  const int64_t cameras = dims[2], h = dims[4], w = dims[5], perFrame = cameras * 3 * h * w;

  // Every buffer up front: the last F frames (slot t % F), the window run()
  // reads, the copies of step()'s outputs. The loop allocates nothing.
  std::vector<float> frames(F * perFrame), window(F * perFrame);
  std::vector<int64_t> ids(instruction.begin(), instruction.end());  // one token a byte
  for (int64_t &t : ids) t &= 0xff;
  tiny::Inputs in;
  in.t[text] = {ids.data(), tiny::DType::i64, 2, {1, int64_t(ids.size())}};
  tiny::Inputs full = in;
  full.t[images] = {window.data(), tiny::DType::f32, 6, {1, F, cameras, 3, h, w}};
  tiny::Outputs stepOut, runOut;
  std::vector<std::vector<unsigned char>> stepCopy(tiny::kNumOutputs);
  for (int j = 0; j < tiny::kNumOutputs; ++j) {
    stepCopy[j].resize(tiny::Model::output_max_bytes(j));
    stepOut.into[j] = {stepCopy[j].data(), stepCopy[j].size()};
  }

  std::vector<double> tickMs, runMs;
  double worst = 0;
  for (int t = 0; t < ticks; ++t) {
    // The newest frame: smooth gradients moving with t, a phase per camera.
    float *frame = frames.data() + (t % F) * perFrame;
    for (int64_t i = 0; i < perFrame; ++i) {
      int64_t cam = i / (3 * h * w), c = i / (h * w) % 3, y = i / w % h, x = i % w;
      frame[i] = std::sin(0.3f * x + 0.2f * y + 0.7f * cam + float(c) - 0.4f * t);
    }
    tiny::Tensor tick{frame, tiny::DType::f32, 6, {1, 1, cameras, 3, h, w}};

    Clock::time_point t0 = Clock::now();
    tiny::Status s = model.push_frame(tick);
    if (s) s = model.step(in, stepOut);
    tickMs.push_back(msSince(t0));
    if (!s) return fail("push_frame + step", s);

    // The same window for run(): the last F frames, oldest first; before F
    // frames were pushed, frame 0 stands in for the missing ones.
    for (int j = 0; j < F; ++j) {
      int f = std::max(0, t - (F - 1) + j);
      std::memcpy(window.data() + j * perFrame, frames.data() + (f % F) * perFrame, perFrame * 4);
    }
    t0 = Clock::now();
    s = model.run(full, runOut);
    runMs.push_back(msSince(t0));
    if (!s) return fail("run", s);
    for (int j = 0; j < tiny::kNumOutputs; ++j)
      worst = std::max(worst, difference(stepOut.t[j], runOut.t[j]));
  }

  // The last tick's outputs, as step() gave them.
  const float *traj = static_cast<const float *>(stepOut.t[tiny::kOutput_trajectory].data);
  std::printf("instruction: \"%s\"; %d ticks of %lld cameras, windows of F = %d frames\n",
              instruction.c_str(), ticks, static_cast<long long>(cameras), F);
  std::printf("trajectory at tick %d (x, y, heading):\n", ticks - 1);
  for (int64_t i = 0; i < stepOut.t[tiny::kOutput_trajectory].shape[1]; ++i)
    std::printf("  %2lld: % .4f % .4f % .4f\n", static_cast<long long>(i), traj[3 * i], traj[3 * i + 1],
                traj[3 * i + 2]);
  if (int chosen = tiny::Model::output_index("chosen"), scores = tiny::Model::output_index("scores");
      chosen >= 0 && scores >= 0) {  // compiled with the trajectory scorer (export.py --scorer)
    int64_t c = *static_cast<const int64_t *>(stepOut.t[chosen].data);
    std::printf("scorer: candidate %lld of %lld chosen (0 is the decoder's own), score %.4f\n",
                static_cast<long long>(c), static_cast<long long>(stepOut.t[scores].shape[1]),
                static_cast<const float *>(stepOut.t[scores].data)[c]);
  }
  double tick = median(tickMs), run = median(runMs);
  std::printf("per tick: push_frame + step %.3f ms, run() on the window %.3f ms (medians): %.0f %% saved\n",
              tick, run, 100 * (1 - tick / run));
  if (worst > 1e-6) {
    std::fprintf(stderr, "driving_loop: step() differs from run() on its window by %.3g (> 1e-6)\n", worst);
    return 1;
  }
  std::printf("every step() matches run() on its window (largest difference %.3g of max |run()|)\n", worst);
  return 0;
}
