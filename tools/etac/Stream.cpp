#include "Stream.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <vector>

#include "TensorIO.h"
#include "etac/eval/Evaluator.h"
#include "etac/ir/Error.h"
#include "etac/passes/FrameSeparable.h"

namespace etac {

namespace fs = std::filesystem;

namespace {

double msSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

// The window of F per-frame tensors `ring` (by slot), oldest first, after
// `pushed` pushes: slot of window position j (the oldest pushed frame for
// the positions before the first push).
int64_t slotOf(int64_t j, int64_t pushed, int64_t frames) {
  int64_t have = std::min(pushed, frames);
  int64_t k = std::max<int64_t>(0, j - (frames - have));  // k-th oldest of the frames held
  return (pushed - have + k) % frames;
}

}  // namespace

int runStreamInterpreted(const Graph &g, const StreamRunOptions &o) {
  FrameSplit s = splitFramePrefix(g);
  const Value *images = s.frame->inputs.at(0);
  std::vector<fs::path> ticks;
  if (!fs::is_directory(o.framesDir)) fail("--stream-frames: ", o.framesDir, ": not a directory");
  for (const auto &e : fs::directory_iterator(o.framesDir))
    if (e.path().extension() == ".npy") ticks.push_back(e.path());
  std::sort(ticks.begin(), ticks.end());
  if (ticks.empty()) fail("--stream-frames: ", o.framesDir, ": no .npy files");
  for (const Value *v : s.rest->inputs)
    if (v->name.size() < 7 || v->name.compare(v->name.size() - 7, 7, ".window") != 0)
      if (!o.feeds.count(v->name))
        fail("input '", v->name, "' is not given; pass --input ", v->name, "=FILE.npy");

  // The full images window, for --stream-check: the images input stacks
  // frames at its frame axis.
  const Value *fullImages = nullptr;
  for (const Value *v : g.inputs)
    if (v->name == images->name) fullImages = v;
  int64_t imgPre = 1, imgPost = 1, axis = -1;
  for (size_t i = 0; i < images->type.rank(); ++i)
    if (!(images->type.dims[i] == fullImages->type.dims[i])) axis = static_cast<int64_t>(i);
  if (s.frames == 1) axis = 0;  // nothing to stack
  for (int64_t i = 0; i < static_cast<int64_t>(images->type.rank()); ++i)
    (i < axis ? imgPre : imgPost) *= i == axis ? 1 : images->type.dims[i].value();

  std::vector<std::vector<Tensor>> ring(s.frames);  // slot -> per-cut encodings
  std::vector<Tensor> imageRing(s.frames);          // for the check
  std::vector<double> tickMs, fullMs;
  double worst = 0;
  int64_t pushed = 0;
  for (const fs::path &tick : ticks) {
    Tensor img = readNpyTensor(tick.string());
    if (img.type() != images->type)
      fail(tick.string(), ": the array is ", img.type().str(), " but one tick's images are ",
           images->type.str());
    auto t0 = std::chrono::steady_clock::now();
    // push_frame: encode the newest frame into its slot.
    std::map<std::string, Tensor> enc = evaluateGraph(*s.frame, {{images->name, img}});
    int64_t slot = pushed % s.frames;
    ring[slot].clear();
    for (const auto &w : s.windows) ring[slot].push_back(enc.at(w.frameOutput));
    imageRing[slot] = img;
    ++pushed;
    // step: the rest on the window.
    std::map<std::string, Tensor> feeds = o.feeds;
    for (size_t c = 0; c < s.windows.size(); ++c) {
      const FrameSplit::Window &w = s.windows[c];
      const Value *in = s.rest->findValue(w.restInput);
      std::vector<int64_t> shape;
      for (const Dim &d : in->type.dims) shape.push_back(d.value());
      Tensor win(in->type.dtype, shape);
      for (int64_t j = 0; j < s.frames; ++j)
        copyFrameIntoWindow(ring[slotOf(j, pushed, s.frames)][c].raw(), win.raw(), j, s.frames, w.pre, w.post,
                            dtypeSize(in->type.dtype));
      feeds[w.restInput] = win;
    }
    std::map<std::string, Tensor> outs = evaluateGraph(*s.rest, feeds);
    tickMs.push_back(msSince(t0));

    char name[32];
    std::snprintf(name, sizeof name, "tick_%03lld", static_cast<long long>(pushed - 1));
    fs::path dir = fs::path(o.outputDir) / name;
    fs::create_directories(dir);
    for (const auto &[k, v] : outs) writeNpyTensor((dir / (k + ".npy")).string(), v);
    if (o.dump) {
      fs::create_directories(dir / "window");
      fs::create_directories(dir / "frame");
      for (const auto &w : s.windows) {
        writeNpyTensor((dir / "window" / (w.restInput + ".npy")).string(), feeds.at(w.restInput));
        writeNpyTensor((dir / "frame" / (w.frameOutput + ".npy")).string(), enc.at(w.frameOutput));
      }
    }

    if (o.check) {
      std::vector<int64_t> shape;
      for (const Dim &d : fullImages->type.dims) shape.push_back(d.value());
      Tensor window(fullImages->type.dtype, shape);
      for (int64_t j = 0; j < s.frames; ++j)
        copyFrameIntoWindow(imageRing[slotOf(j, pushed, s.frames)].raw(), window.raw(), j, s.frames, imgPre,
                            imgPost, dtypeSize(fullImages->type.dtype));
      std::map<std::string, Tensor> full = o.feeds;
      full[fullImages->name] = window;
      auto t1 = std::chrono::steady_clock::now();
      std::map<std::string, Tensor> want = evaluateGraph(g, full);
      fullMs.push_back(msSince(t1));
      double err = 0;
      for (const auto &[k, v] : want) err = std::max(err, relativeError(outs.at(k), v));
      worst = std::max(worst, err);
      std::cout << name << ": step vs run() on the same window: max relative error " << err << "\n";
    }
  }
  std::cout << "stream: " << ticks.size() << " ticks of " << s.frames << "-frame windows; median tick "
            << median(tickMs) << " ms";
  if (o.check) std::cout << ", median full run " << median(fullMs) << " ms (reference evaluator)";
  std::cout << "\n";
  if (o.check && !(worst <= o.tolerance)) {
    std::cerr << "etac: error: --stream-check: a step differs from run() on its window by " << worst
              << " (tolerance " << o.tolerance << ")\n";
    return 1;
  }
  return 0;
}

}  // namespace etac
