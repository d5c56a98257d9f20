// The generated library's contract, tested on the compiled tiny model (built
// by compile_tiny.sh): every bad call gets an error status naming what is
// wrong, and the model still works afterwards; bad weights files are refused
// at construction; run() allocates nothing; separate Model objects run
// concurrently from several threads with the single-threaded results; the
// results match PyTorch's reference.
//   contract_test WEIGHTS EXPORT_A EXPORT_B WORK_DIR
// EXPORT_*: models/export.py folders (inputs/*.npy, reference/trajectory.npy)
// at two text lengths, both within the library's compiled range.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <thread>
#include <vector>

#include "etac/runtime/Npy.h"
#include "tiny.h"
#include "tiny_c.h"

// The malloc family, counted (g_counting, g_allocations): one TU only.
#include "CountingMalloc.h"

namespace {

int g_failures = 0;

// The threads of this process (Linux: /proc/self/task).
int processThreads() {
  int n = 0;
  for (const auto &e : std::filesystem::directory_iterator("/proc/self/task")) n += e.is_directory();
  return n;
}

void expect(bool ok, const std::string &what) {
  std::printf("%s %s\n", ok ? "ok  " : "FAIL", what.c_str());
  if (!ok) ++g_failures;
}

// An error status whose message contains `needle`.
void expectError(const tiny::Status &s, const std::string &needle, const std::string &what) {
  bool ok = !s && s.message.find(needle) != std::string::npos;
  expect(ok, what + (ok ? ": \"" + s.message + "\""
                        : ": got " + (s ? std::string("success") : "\"" + s.message + "\"") +
                              ", expected an error containing \"" + needle + "\""));
}

etac::rt::NpyArray load(const std::string &path) {
  etac::rt::NpyArray a;
  std::string err = etac::rt::readNpy(path, a);
  if (!err.empty()) {
    std::fprintf(stderr, "contract_test: %s\n", err.c_str());
    std::exit(2);
  }
  return a;
}

// One export's inputs, as the library's Inputs.
struct Case {
  std::vector<etac::rt::NpyArray> arrays;
  etac::rt::NpyArray reference;
  tiny::Inputs in;
  int dynamicInput = 0, dynamicAxis = 0;  // largestCase: where the dynamic dim is
};

Case loadCase(const std::string &dir) {
  Case c;
  c.arrays.resize(tiny::kNumInputs);
  for (int i = 0; i < tiny::kNumInputs; ++i) {
    const tiny::TensorInfo &info = tiny::Model::input_info(i);
    etac::rt::NpyArray &a = c.arrays[i] = load(dir + "/inputs/" + info.name + ".npy");
    c.in.t[i].data = a.data.data();
    c.in.t[i].dtype = info.dtype;
    c.in.t[i].rank = int(a.shape.size());
    for (size_t d = 0; d < a.shape.size(); ++d) c.in.t[i].shape[d] = a.shape[d];
    c.in.t[i].bytes = a.data.size();
  }
  c.reference = load(dir + "/reference/trajectory.npy");
  return c;
}

std::vector<float> trajectory(const tiny::Outputs &out) {
  const tiny::Tensor &t = out.t[tiny::kOutput_trajectory];
  const float *p = static_cast<const float *>(t.data);
  return std::vector<float>(p, p + t.bytes / sizeof(float));
}

// max |got - ref| / max |ref|, as tests/e2e/compare_npy.py.
double relError(const std::vector<float> &got, const etac::rt::NpyArray &ref) {
  const float *r = reinterpret_cast<const float *>(ref.data.data());
  size_t n = ref.data.size() / sizeof(float);
  if (got.size() != n) return INFINITY;
  double num = 0, den = 0;
  for (size_t i = 0; i < n; ++i) {
    num = std::max(num, double(std::fabs(got[i] - r[i])));
    den = std::max(den, double(std::fabs(r[i])));
  }
  return num / std::max(den, 1e-30);
}

std::string readFile(const std::string &path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

void writeFile(const std::string &path, const std::string &bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

void badCalls(tiny::Model &m, const Case &good) {
  tiny::Outputs out;
  auto with = [&](auto change) {
    tiny::Inputs in = good.in;
    change(in);
    return m.run(in, out);
  };
  const int img = tiny::kInput_images, txt = tiny::kInput_text_ids;
  expectError(with([&](tiny::Inputs &in) { in.t[img].data = nullptr; }), "'images' has no data",
              "null input data");
  expectError(with([&](tiny::Inputs &in) { in.t[txt].dtype = tiny::DType::f32; }), "'text_ids' has dtype f32",
              "wrong dtype");
  expectError(with([&](tiny::Inputs &in) { in.t[img].rank = 3; }), "'images' has rank 3", "wrong rank");
  expectError(with([&](tiny::Inputs &in) { in.t[img].rank = 1000; }), "has rank 1000", "absurd rank");
  expectError(with([&](tiny::Inputs &in) { in.t[img].shape[1] += 1; }), "'images' has dim 1",
              "wrong static dim");
  expectError(with([&](tiny::Inputs &in) { in.t[txt].shape[1] = 1 << 20; }), "outside",
              "dynamic dim beyond the compiled maximum");
  expectError(with([&](tiny::Inputs &in) { in.t[txt].shape[1] = -5; }), "outside", "negative dynamic dim");
  expectError(with([&](tiny::Inputs &in) { in.t[txt].shape[1] = 0; }), "outside", "zero dynamic dim");
  expectError(with([&](tiny::Inputs &in) { in.t[img].bytes -= 4; }), "input 'images' has",
              "input buffer too small");
  expectError(with([&](tiny::Inputs &in) { in.t[txt].shape[1] += 1; }), "input 'text_ids' has",
              "dims that disagree with the data size");

  std::vector<float> small(3);
  out.into[tiny::kOutput_trajectory] = {small.data(), small.size() * sizeof(float)};
  expectError(m.run(good.in, out), "output buffer 'trajectory' has 12 bytes", "output buffer too small");
  expect(small == std::vector<float>(3, 0.f), "a refused output buffer is left untouched");
}

void cApi(const std::string &weights, const Case &good) {
  expect(tiny_run(nullptr, nullptr, nullptr, nullptr, nullptr) != 0, "C: tiny_run(NULL model) fails");
  expect(std::strlen(tiny_error(nullptr)) > 0, "C: tiny_error(NULL) names the problem");
  expect(tiny_input_name(-1) == nullptr && tiny_input_name(tiny_num_inputs()) == nullptr,
         "C: tiny_input_name out of range is NULL");
  expect(tiny_output_name(7) == nullptr && tiny_output_max_bytes(7) == 0, "C: output index out of range");
  expect(tiny::Model::input_info(-3).rank == -1, "C++: input_info out of range has rank -1");

  tiny_model *m = tiny_create(weights.c_str());
  expect(m && std::strlen(tiny_error(m)) == 0, "C: tiny_create");
  const void *inputs[tiny::kNumInputs];
  const int64_t *shapes[tiny::kNumInputs];
  size_t bytes[tiny::kNumInputs];
  for (int i = 0; i < tiny::kNumInputs; ++i) {
    inputs[i] = good.in.t[i].data;
    shapes[i] = good.in.t[i].shape;
    bytes[i] = good.in.t[i].bytes;
  }
  const void *outs[tiny::kNumOutputs];
  int64_t outShapes[tiny::kNumOutputs][8];
  // Each call first, then its message (argument order is unspecified).
  auto expectFails = [&](int rc, const char *needle, const std::string &what) {
    std::string msg = tiny_error(m);
    expect(rc != 0 && msg.find(needle) != std::string::npos, "C: " + what + ": \"" + msg + "\"");
  };
  expectFails(tiny_run(m, nullptr, shapes, outs, outShapes), "must not be NULL", "NULL inputs");
  expectFails(tiny_run(m, inputs, shapes, nullptr, outShapes), "outputs must not be NULL", "NULL outputs");
  const int64_t *noShape[tiny::kNumInputs] = {nullptr};
  expectFails(tiny_run(m, inputs, noShape, outs, outShapes), "is NULL", "NULL input shape");
  std::vector<float> traj(tiny_output_max_bytes(tiny::kOutput_trajectory) / sizeof(float));
  void *into[tiny::kNumOutputs] = {traj.data()};
  size_t small[tiny::kNumOutputs] = {8};
  expectFails(tiny_run_into(m, inputs, bytes, shapes, into, small, outShapes),
              "output buffer 'trajectory' has 8", "output too small");
  size_t shortIn[tiny::kNumInputs];
  for (int i = 0; i < tiny::kNumInputs; ++i) shortIn[i] = bytes[i] / 2;
  size_t enough[tiny::kNumOutputs] = {traj.size() * sizeof(float)};
  expectFails(tiny_run_into(m, inputs, shortIn, shapes, into, enough, outShapes), "its shape needs",
              "input too small");
  expect(tiny_run_into(m, inputs, bytes, shapes, into, enough, outShapes) == 0 &&
             std::strlen(tiny_error(m)) == 0,
         "C: tiny_run_into succeeds and clears the error");
  size_t n = size_t(outShapes[0][0] * outShapes[0][1] * outShapes[0][2]);
  double err =
      relError(std::vector<float>(traj.begin(), traj.begin() + std::min(n, traj.size())), good.reference);
  expect(err < 1e-4, "C: tiny_run_into output vs PyTorch: " + std::to_string(err));
  tiny_destroy(m);
  tiny_destroy(nullptr);

  m = tiny_create("/nonexistent/weights.bin");
  expectFails(1, "cannot open", "missing weights file");
  expectFails(tiny_run(m, inputs, shapes, outs, outShapes), "cannot open", "running a model without weights");
  tiny_destroy(m);
}

void badWeights(const std::string &weights, const std::string &work) {
  const std::string good = readFile(weights);
  auto tryFile = [&](const std::string &bytes, const std::string &needle, const std::string &what) {
    std::string path = work + "/bad-weights.bin";
    writeFile(path, bytes);
    tiny::Model m(path);
    expectError(m.status(), needle, "weights: " + what);
    tiny::Inputs in;
    tiny::Outputs out;
    expectError(m.run(in, out), needle, "weights: run() of a model with " + what);
  };
  tryFile(good.substr(0, good.size() / 2), "truncated", "truncated file");
  tryFile("", "not an etac weights file", "empty file");
  std::string corrupt = good;
  corrupt[corrupt.size() / 2] ^= 0x10;
  tryFile(corrupt, "corrupted", "one flipped bit");
  std::string magic = good;
  magic[0] = 'X';
  tryFile(magic, "not an etac weights file", "wrong magic");
  std::string other = good;
  other[16] ^= 1;  // the recorded checksum
  tryFile(other, "another compilation", "another compilation's header");
  tiny::Model missing(work + "/no-such-file.bin");
  expectError(missing.status(), "cannot open", "weights: missing file");
}

// The inputs at the largest legal size: the one input axis that differs
// between the two exports (the dynamic dim) stretched to the library's
// compiled maximum, its data repeated along that axis.
Case largestCase(const Case &a, const Case &b) {
  Case c = b;
  for (int i = 0; i < tiny::kNumInputs; ++i)
    for (int d = 0; d < b.in.t[i].rank; ++d) {
      if (a.in.t[i].shape[d] == b.in.t[i].shape[d]) continue;
      int64_t max = tiny::Model::dynamic_dim_max(0);
      const tiny::Tensor &t = b.in.t[i];
      int64_t outer = 1, inner = 1;
      for (int k = 0; k < d; ++k) outer *= t.shape[k];
      for (int k = d + 1; k < t.rank; ++k) inner *= t.shape[k];
      size_t elem = t.bytes / size_t(outer * t.shape[d] * inner);
      std::vector<unsigned char> data(size_t(outer * max * inner) * elem);
      const unsigned char *src = static_cast<const unsigned char *>(t.data);
      for (int64_t o = 0; o < outer; ++o)
        for (int64_t x = 0; x < max; ++x)
          std::memcpy(&data[size_t((o * max + x) * inner) * elem],
                      src + size_t((o * t.shape[d] + x % t.shape[d]) * inner) * elem, size_t(inner) * elem);
      c.arrays[i].data = std::move(data);
      c.in.t[i].data = c.arrays[i].data.data();
      c.in.t[i].shape[d] = max;
      c.in.t[i].bytes = c.arrays[i].data.size();
      c.dynamicInput = i;
      c.dynamicAxis = d;
    }
  return c;
}

}  // namespace

int main(int argc, char **argv) {
  if (argc != 5) {
    std::fprintf(stderr, "usage: contract_test WEIGHTS EXPORT_A EXPORT_B WORK_DIR\n");
    return 2;
  }
  std::string weights = argv[1], work = argv[4];
  Case a = loadCase(argv[2]), b = loadCase(argv[3]);

  tiny::Model m(weights);
  expect(bool(m.status()), "construction: " + m.status().message);
  tiny::Outputs out;
  tiny::Status s = m.run(a.in, out);
  expect(bool(s), "run A: " + s.message);
  std::vector<float> goldA = trajectory(out);
  expect(relError(goldA, a.reference) < 1e-4,
         "run A vs PyTorch: " + std::to_string(relError(goldA, a.reference)));
  s = m.run(b.in, out);
  std::vector<float> goldB = trajectory(out);
  expect(s && relError(goldB, b.reference) < 1e-4,
         "run B vs PyTorch: " + std::to_string(relError(goldB, b.reference)));

  badCalls(m, a);
  s = m.run(a.in, out);
  expect(s && trajectory(out) == goldA, "after the refused calls the model still gives the same result");

  // set_num_threads(): the kernels' pool has exactly that many threads (the
  // caller and n - 1 workers), started by the call itself (not by the next
  // run, where a thread's creation would allocate), also below the count it
  // started with; a run keeps them, and the results do not depend on it.
  for (int n : {1, 3, 2}) {
    m.set_num_threads(n);
    int before = processThreads();
    s = m.run(a.in, out);
    int after = processThreads();
    expect(s && trajectory(out) == goldA && before == n && after == n,
           "set_num_threads(" + std::to_string(n) + "): " + std::to_string(before) + " threads, " +
               std::to_string(after) + " after a run, result " +
               (s && trajectory(out) == goldA ? "identical" : "different: " + s.message));
  }
  // Resized while other threads run: each run keeps its pool, results identical.
  {
    std::atomic<int> differ{0};
    std::atomic<bool> done{false};
    std::vector<std::thread> runners;
    for (int t = 0; t < 2; ++t)
      runners.emplace_back([&] {
        tiny::Model mt(weights);
        tiny::Outputs o;
        for (int r = 0; r < 6; ++r)
          if (!mt.run(a.in, o) || trajectory(o) != goldA) ++differ;
      });
    std::thread resizer([&] {
      for (int r = 0; !done; ++r) m.set_num_threads(1 + r % 3);
    });
    for (std::thread &th : runners) th.join();
    done = true;
    resizer.join();
    expect(differ == 0, "set_num_threads() in a loop while 2 threads run models: " +
                            std::to_string(differ.load()) + " of 12 runs differ");
  }
  std::vector<float> mine(goldA.size() + 5, -1.f);
  out.into[tiny::kOutput_trajectory] = {mine.data(), mine.size() * sizeof(float)};
  s = m.run(a.in, out);
  expect(s && out.t[tiny::kOutput_trajectory].data == mine.data() &&
             std::equal(goldA.begin(), goldA.end(), mine.begin()) && mine.back() == -1.f,
         "output copied into the caller's buffer, nothing past it written");
  out.into[tiny::kOutput_trajectory] = {};

  cApi(weights, a);
  badWeights(weights, work);

#ifdef ETAC_UNDER_ASAN
  std::printf("skip no-heap check (AddressSanitizer owns malloc)\n");
#else
  // Positive control: the counter sees a deliberate allocation.
  long seen = countedDeliberateAllocation();
  expect(seen > 0, "the allocation counter sees a deliberate allocation (" + std::to_string(seen) + ")");
  // A new model: its scratch is sized at construction for the compiled
  // maxima, so its very first run, at the largest legal input, and every
  // run after it allocate nothing.
  Case big = largestCase(a, b);
  {
    tiny::Model fresh(weights);
    tiny::Outputs o;
    g_allocations = 0;
    g_counting = true;
    const tiny::Inputs *order[] = {&big.in, &a.in, &b.in, &big.in};
    for (const tiny::Inputs *in : order) {
      s = fresh.run(*in, o);
      if (!s) break;
    }
    g_counting = false;
    expect(bool(s) && g_allocations == 0,
           "run() makes no heap allocation: a new model's first run at the compiled maximum (" +
               std::to_string(big.in.t[big.dynamicInput].shape[big.dynamicAxis]) + ") then smaller ones (" +
               std::to_string(g_allocations.load()) + " allocations" + (s ? "" : "; " + s.message) + ")");
  }
  g_allocations = 0;
  g_counting = true;
  tiny::Inputs bad = a.in;
  bad.t[tiny::kInput_images].data = nullptr;
  s = m.run(bad, out);
  g_counting = false;
  expect(!s, "a refused run() returns its error (allocations building the message: " +
                 std::to_string(g_allocations.load()) + ", allowed)");
#endif

  // Several threads, one Model each, inputs alternating: every result must
  // be bit-identical to the single-threaded one.
  const int kThreads = 4, kRuns = 4;
  std::vector<int> mismatches(kThreads, 0);
  std::vector<std::thread> pool;
  for (int t = 0; t < kThreads; ++t)
    pool.emplace_back([&, t] {
      tiny::Model mt(weights);
      tiny::Outputs o;
      for (int r = 0; r < kRuns; ++r) {
        bool useA = (t + r) % 2 == 0;
        tiny::Status st = mt.run(useA ? a.in : b.in, o);
        if (!st || trajectory(o) != (useA ? goldA : goldB)) ++mismatches[t];
      }
    });
  for (std::thread &th : pool) th.join();
  int bad_runs = 0;
  for (int x : mismatches) bad_runs += x;
  expect(bad_runs == 0, std::to_string(kThreads) + " threads x " + std::to_string(kRuns) +
                            " runs on separate models: " + std::to_string(bad_runs) +
                            " differ from single-threaded");

  std::printf("contract_test: %s (%d failed)\n", g_failures ? "FAILED" : "all ok", g_failures);
  return g_failures ? 1 : 0;
}
