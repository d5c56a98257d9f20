// vla_demo: drives the generated `tiny` library like an application would -
// a synthetic multi-camera clip and a driving instruction in, a trajectory
// and the latency out.
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "tiny.h"

namespace {

// The dims of an input's declared shape ("[1,3,6,3,32,32]", "[1,text_len]"),
// with the dynamic dim text_len set to `textLen`.
std::vector<int64_t> dimsOf(const tiny::TensorInfo &info, int64_t textLen) {
  std::vector<int64_t> dims;
  std::string s = info.shape;
  size_t at = 1;
  while (at < s.size()) {
    size_t end = s.find_first_of(",]", at);
    std::string d = s.substr(at, end - at);
    dims.push_back(std::isdigit(static_cast<unsigned char>(d[0])) ? std::atoll(d.c_str()) : textLen);
    at = end + 1;
  }
  return dims;
}

}  // namespace

int main(int argc, char **argv) {
  std::string instruction =
      argc > 1 ? argv[1] : "turn left at the next intersection, then stop behind the bus";
  tiny::Model model(TINY_WEIGHTS);
  if (!model.status()) {
    std::fprintf(stderr, "vla_demo: %s\n", model.status().message.c_str());
    return 1;
  }

  // The instruction, one token per byte (tiny's vocabulary has 256 entries).
  std::vector<int64_t> ids(instruction.begin(), instruction.end());
  for (int64_t &t : ids) t &= 0xff;

  // A synthetic clip: frames x cameras of smooth moving gradients, a
  // different phase per camera.
  int images = tiny::Model::input_index("images"), text = tiny::Model::input_index("text_ids");
  std::vector<int64_t> imgDims = dimsOf(tiny::Model::input_info(images), 0);
  int64_t n = 1;
  for (int64_t d : imgDims) n *= d;
  std::vector<float> clip(n);
  int64_t h = imgDims[imgDims.size() - 2], w = imgDims.back(), perImage = 3 * h * w;
  for (int64_t i = 0; i < n; ++i) {
    int64_t image = i / perImage, y = (i / w) % h, x = i % w, c = (i / (h * w)) % 3;
    clip[i] = std::sin(0.3f * x + 0.2f * y + 0.7f * image + float(c));
  }

  tiny::Inputs in;
  in.t[images] = {clip.data(), tiny::DType::f32, int(imgDims.size()), {}};
  std::copy(imgDims.begin(), imgDims.end(), in.t[images].shape);
  in.t[text] = {ids.data(), tiny::DType::i64, 2, {1, int64_t(ids.size())}};

  tiny::Outputs out;
  std::vector<double> ms;
  for (int r = 0; r < 10; ++r) {
    auto t0 = std::chrono::steady_clock::now();
    tiny::Status s = model.run(in, out);
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    if (!s) {
      std::fprintf(stderr, "vla_demo: %s\n", s.message.c_str());
      return 1;
    }
  }
  std::sort(ms.begin(), ms.end());

  const tiny::Tensor &traj = out.t[tiny::Model::output_index("trajectory")];
  const float *p = static_cast<const float *>(traj.data);
  std::printf("instruction: \"%s\" (%zu tokens)\n", instruction.c_str(), ids.size());
  std::printf("trajectory (x, y, heading):\n");
  for (int64_t i = 0; i < traj.shape[1]; ++i)
    std::printf("  %2lld: % .4f % .4f % .4f\n", static_cast<long long>(i), p[3 * i], p[3 * i + 1],
                p[3 * i + 2]);
  std::printf("latency: median %.3f ms over %zu runs (arena %zu KiB)\n", ms[ms.size() / 2], ms.size(),
              model.arena_bytes() / 1024);
  return 0;
}
