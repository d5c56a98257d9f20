// The streaming API of a library compiled with etac compile --stream (--name
// ETAC_NAME, tiny unless the build says otherwise: tests/e2e/stream_api/
// CMakeLists.txt): over a sequence of ticks of distinct frames, every step()
// after push_frame() equals run() of the same library on that tick's window
// of images (the last F frames, oldest first, the first frame repeated before
// F were pushed): bitwise for integer outputs, within TOL (relative to the
// output's scale) for float ones. Also: step() before any push_frame() and
// after reset() is an error status; a push_frame() of a bad shape is refused
// and leaves the ring as it was; push_frame and step make no heap call; the C
// API (NAME_push_frame / NAME_step / NAME_reset) gives the same outputs.
//   stream_api_test WEIGHTS TICKS_DIR TEXT_IDS.npy TOL
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include ETAC_HEADER
#include ETAC_C_HEADER
#include "etac/runtime/Npy.h"

// The library's namespace and its C API's prefix (NAME_create, NAME_step, ...).
namespace lib = ETAC_NAME;
#define ETAC_C_JOIN2(a, b) a##_##b
#define ETAC_C_JOIN(a, b) ETAC_C_JOIN2(a, b)
#define C_API(f) ETAC_C_JOIN(ETAC_NAME, f)

// The malloc family, counted (g_counting, g_allocations): one TU only.
#include "CountingMalloc.h"

namespace {

int g_failures = 0;

void expect(bool ok, const std::string &what) {
  if (!ok) {
    std::fprintf(stderr, "FAIL: %s\n", what.c_str());
    ++g_failures;
  }
}

lib::Tensor view(const etac::rt::NpyArray &a, lib::DType t) {
  lib::Tensor r;
  r.data = a.data.data();
  r.dtype = t;
  r.rank = int(a.shape.size());
  r.bytes = a.data.size();
  for (size_t i = 0; i < a.shape.size(); ++i) r.shape[i] = a.shape[i];
  return r;
}

size_t elemBytes(lib::DType t) {
  switch (t) {
    case lib::DType::f64:
    case lib::DType::i64:
    case lib::DType::u64:
      return 8;
    case lib::DType::f16:
    case lib::DType::bf16:
    case lib::DType::i16:
    case lib::DType::u16:
      return 2;
    case lib::DType::i8:
    case lib::DType::u8:
    case lib::DType::boolean:
      return 1;
    default:
      return 4;
  }
}

std::vector<unsigned char> bytesOf(const lib::Tensor &t) {
  size_t n = elemBytes(t.dtype);
  for (int i = 0; i < t.rank; ++i) n *= size_t(t.shape[i]);
  const unsigned char *p = static_cast<const unsigned char *>(t.data);
  return std::vector<unsigned char>(p, p + n);
}

// The largest difference of `got` from `want` relative to want's scale
// (float32 outputs), or 0/inf for equal/different integer outputs.
double difference(lib::DType t, const std::vector<unsigned char> &got,
                  const std::vector<unsigned char> &want) {
  if (got.size() != want.size()) return INFINITY;
  if (t != lib::DType::f32) return got == want ? 0.0 : INFINITY;
  const float *g = reinterpret_cast<const float *>(got.data());
  const float *w = reinterpret_cast<const float *>(want.data());
  double scale = 1e-30, err = 0;
  for (size_t i = 0; i < got.size() / 4; ++i) scale = std::max(scale, double(std::fabs(w[i])));
  for (size_t i = 0; i < got.size() / 4; ++i) {
    double d = std::fabs(double(g[i]) - double(w[i]));
    if (!(d <= err)) err = d;  // a NaN difference is kept (std::max would drop it)
  }
  return std::isnan(err) ? INFINITY : err / scale;
}

}  // namespace

int main(int argc, char **argv) {
  if (argc != 5) {
    std::fprintf(stderr, "usage: stream_api_test WEIGHTS TICKS_DIR TEXT_IDS.npy TOL\n");
    return 2;
  }
  const double tol = std::atof(argv[4]);
  std::vector<std::string> paths;
  for (const auto &e : std::filesystem::directory_iterator(argv[2]))
    if (e.path().extension() == ".npy") paths.push_back(e.path().string());
  std::sort(paths.begin(), paths.end());
  std::vector<etac::rt::NpyArray> frames(paths.size());
  for (size_t t = 0; t < paths.size(); ++t) {
    std::string err = etac::rt::readNpy(paths[t], frames[t]);
    if (!err.empty()) return std::fprintf(stderr, "%s\n", err.c_str()), 2;
  }
  etac::rt::NpyArray ids;
  if (std::string err = etac::rt::readNpy(argv[3], ids); !err.empty())
    return std::fprintf(stderr, "%s\n", err.c_str()), 2;
  const int F = lib::Model::kStreamFrames, img = lib::Model::kStreamImagesInput;
  const int text = lib::Model::input_index("text_ids");
  expect(text >= 0 && img >= 0, "inputs images and text_ids");

  lib::Model m(argv[1]);
  if (!m.status()) return std::fprintf(stderr, "%s\n", m.status().message.c_str()), 2;
  lib::Inputs in;
  in.t[text] = view(ids, ids.descr == "<i4" ? lib::DType::i32 : lib::DType::i64);
  lib::Outputs out;

  // step() before any push_frame(): an error status, nothing run.
  lib::Status s = m.step(in, out);
  expect(!s && s.message.find("push_frame") != std::string::npos,
         "step() before push_frame() is an error naming push_frame (got: " + s.message + ")");

  // One frame's bytes; a window of F frames is F of them side by side (the
  // frame axis is axis 1 after a batch of 1).
  const size_t frameBytes = frames[0].data.size();
  std::vector<unsigned char> window(F * frameBytes);
  lib::Tensor win = view(frames[0], lib::DType::f32);
  win.shape[1] = F;
  win.data = window.data();
  win.bytes = window.size();

  double worst = 0;
  long heap = 0;
  std::vector<std::vector<unsigned char>> lastStep(lib::kNumOutputs);
  for (size_t t = 0; t < frames.size(); ++t) {
    lib::Tensor frame = view(frames[t], lib::DType::f32);
    if (t == 3) {  // a bad push: refused, and the ring as it was
      lib::Tensor bad = frame;
      bad.shape[1] = 2;
      expect(!m.push_frame(bad), "push_frame of a frame axis of 2 is refused");
    }
    g_allocations = 0;
    g_counting = true;
    s = m.push_frame(frame);
    if (s) s = m.step(in, out);
    g_counting = false;
    heap += g_allocations;
    expect(bool(s), "tick " + std::to_string(t) + ": " + s.message);
    if (!s) break;
    std::vector<std::vector<unsigned char>> got(lib::kNumOutputs);
    for (int j = 0; j < lib::kNumOutputs; ++j) got[j] = bytesOf(out.t[j]);
    lastStep = got;
    // The window of this tick, oldest first, frame 0 standing in.
    for (int j = 0; j < F; ++j) {
      long f = std::max(0L, long(t) - (F - 1) + j);
      std::memcpy(window.data() + j * frameBytes, frames[f].data.data(), frameBytes);
    }
    lib::Inputs full = in;
    full.t[img] = win;
    s = m.run(full, out);
    expect(bool(s), "run() tick " + std::to_string(t) + ": " + s.message);
    for (int j = 0; s && j < lib::kNumOutputs; ++j) {
      double d = difference(out.t[j].dtype, got[j], bytesOf(out.t[j]));
      worst = std::max(worst, d);
      expect(d <= tol, "tick " + std::to_string(t) + ": output " + lib::Model::output_info(j).name +
                           ": step() differs from run() on its window by " + std::to_string(d));
    }
  }
#ifdef ETAC_UNDER_ASAN
  std::printf("skip no-heap check (AddressSanitizer owns malloc)\n");
#else
  long seen = countedDeliberateAllocation();
  expect(seen > 0, "the allocation counter sees a deliberate allocation (" + std::to_string(seen) + ")");
  expect(heap == 0, "push_frame + step made " + std::to_string(heap) + " heap calls");
#endif

  // The C API, on a fresh model: the same last tick.
  C_API(model) *c = C_API(create)(argv[1]);
  std::vector<const void *> inputs(lib::kNumInputs, nullptr);
  std::vector<const int64_t *> shapes(lib::kNumInputs, nullptr);
  inputs[text] = ids.data.data();
  shapes[text] = ids.shape.data();
  std::vector<const void *> outs(lib::kNumOutputs);
  std::vector<int64_t[8]> outShapes(lib::kNumOutputs);
  expect(C_API(step)(c, inputs.data(), shapes.data(), outs.data(), outShapes.data()) != 0,
         "C step before C push_frame fails");
  for (size_t t = 0; t < frames.size(); ++t)
    expect(C_API(push_frame)(c, frames[t].data.data(), frames[t].shape.data()) == 0,
           std::string("C push_frame: ") + C_API(error)(c));
  expect(C_API(step)(c, inputs.data(), shapes.data(), outs.data(), outShapes.data()) == 0,
         std::string("C step: ") + C_API(error)(c));
  for (int j = 0; j < lib::kNumOutputs; ++j) {
    lib::Tensor t;
    t.data = outs[j];
    t.dtype = lib::Model::output_info(j).dtype;
    t.rank = lib::Model::output_info(j).rank;
    for (int a = 0; a < t.rank; ++a) t.shape[a] = outShapes[j][a];
    expect(bytesOf(t) == lastStep[j],
           std::string("C API output ") + lib::Model::output_info(j).name + " equals the C++ step()'s");
  }
  C_API(reset)(c);
  expect(C_API(step)(c, inputs.data(), shapes.data(), outs.data(), outShapes.data()) != 0,
         "C step after C reset fails");
  C_API(destroy)(c);

  m.reset();
  expect(!m.step(in, out), "step() after reset() is an error");
  if (g_failures) return 1;
  std::printf(
      "%zu ticks (F = %d): every step() within %.3e of run() on its window; no heap call; C API same\n",
      frames.size(), F, worst);
  return 0;
}
