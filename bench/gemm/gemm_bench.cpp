// etac's Linear kernel against OpenBLAS sgemm at given [M, K] x [K, N]
// shapes: the kernel is made by the kernel library (makeKernel on a Linear
// op whose weight is a Constant, so it is packed as in a compiled model),
// JIT-compiled for the host, and timed like sgemm on the same data (row
// major, C = A B, no bias), the two alternating. Prints ms and GFLOP/s of
// both and their ratio, medians of --repeat runs after two warm-ups (in
// parentheses: the best run, steadier on a busy machine). Not a test;
// bench/gemm.sh runs it.
//   etac_gemm_bench [--threads T] [--repeat N] [--dump DIR] [--knob NAME=V ...] [--cpu-time] [--cold]
//                   [--precision fp32|bf16] [--dynamic-rows] [--peak]
//                   [Bx]M,K,N|swiglu:[Bx]M,K,F|attn:B,L,H,D[,causal] ...
// BxM: x is [B, M, K], as a model's [images, patches, width] (the kernel
// tiles rows per image); OpenBLAS multiplies its B*M rows at once.
// --knob sets a schedule knob (as etac tune would) in every kernel that has it.
// --cpu-time times CPU time instead of the wall clock (see gCpuTime).
// --cold evicts the caches before each timed call (see gCold).
// --peak prints the measured f32 FMA peak instead (see runPeak).
// --dynamic-rows builds the Linear and SwiGLU kernels for any row count (see gDynamicRows).
// swiglu:M,K,F times the SwiGLU kernel (x[M,K], gate and up [K,F], down
// [F,K]; 6 M K F FLOPs) against two sgemm, SiLU(gate) * up, and one sgemm.
// --dump DIR also writes each kernel's assembly and lowered statement
// (DIR/linear_MxKxN.s, .stmt) to see the inner loop.
#include <cblas.h>
#include <malloc.h>
#include <unistd.h>

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <map>
#include <optional>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "etac/codegen/Kernel.h"
#include "etac/codegen/Tune.h"
#include "etac/ir/Graph.h"
#include "etac/ir/OpRegistry.h"

extern "C" void openblas_set_num_threads(int);

namespace {

using namespace etac;

struct Shape {
  int64_t m, k, n;
  int64_t batch = 1;    // BxM,K,N: x is [B, M, K] (a ViT's images of M patches), B*M rows in all
  bool swiglu = false;  // SwiGLU(x[m,k], Wg, Wu [k,n], Wd [n,k]): the fused kernel vs three sgemm
};

// attn:B,L,H,D[,causal]: the Attention kernel over q, k, v [B, L, H*D]
// (scale 1/sqrt(D), no mask, no RoPE) against, per batch and head, sgemm for
// the scores, a vectorised softmax (causal: the keys past the query are
// excluded) and sgemm for the product with v.
struct AttentionShape {
  int64_t b, l, h, d;
  bool causal = false;
};

// gate = SiLU(gate) * up, vectorised (Eigen's packet exp) and split over the
// threads, so the baseline's element-wise step is not a scalar serial loop.
void siluTimes(std::vector<float> &gate, const std::vector<float> &up, int threads) {
  auto part = [&](size_t lo, size_t hi) {
    Eigen::Map<Eigen::ArrayXf> g(gate.data() + lo, Eigen::Index(hi - lo));
    Eigen::Map<const Eigen::ArrayXf> u(up.data() + lo, Eigen::Index(hi - lo));
    g = g / (1.f + (-g).exp()) * u;
  };
  size_t n = gate.size(), parts = size_t(std::max(1, threads)), chunk = (n + parts - 1) / parts;
  std::vector<std::thread> pool;
  for (size_t t = 1; t < parts; ++t)
    pool.emplace_back(part, std::min(n, t * chunk), std::min(n, (t + 1) * chunk));
  part(0, std::min(n, chunk));
  for (std::thread &t : pool) t.join();
}

// --cpu-time: time the process's CPU time instead of the wall clock. On a
// busy machine it is steadier (time slices given to other jobs are not
// counted); with several threads it adds up their CPU time, spinning
// included, so it compares schedules, not runtimes.
bool gCpuTime = false;

// --cold: before each timed call, write a buffer larger than any cache (not
// timed), so the call reads its weights and operands from memory, as a
// model's run does, where each layer's weights are read once per run.
bool gCold = false;
// --dynamic-rows: x's row dim (M) is a symbol, as a model's sequence length
// (text_len + 384 in bench's LLM): the kernel is built for any row count,
// and run at M.
bool gDynamicRows = false;
void evictCaches() {
  static std::vector<char> junk(size_t(256) << 20);
  static char v = 0;
  ++v;
  for (size_t i = 0; i < junk.size(); i += 64) junk[i] = v;
}

// As every runtime of bench/run.sh: the mean of the two middle values for an even count.
double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  size_t h = v.size() / 2;
  return v.size() % 2 ? v[h] : (v[h - 1] + v[h]) / 2;
}

// Times f and g alternately (two warm-ups each, as bench/run.sh gives every runtime), so both see the same
// machine load; returns their times in ms, sorted.
template <typename F, typename G>
std::pair<std::vector<double>, std::vector<double>> timeBoth(F &&f, G &&g, int repeat) {
  for (int w = 0; w < 2; ++w) {  // warm-up: JIT, caches, thread pools
    f();
    g();
  }
  std::vector<double> a, b;
  auto ms = [](auto &&fn) {
    if (gCold) evictCaches();
    if (gCpuTime) {  // the process's CPU time: what other jobs on the machine take is not counted
      timespec t0{}, t1{};
      clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t0);
      fn();
      clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t1);
      return (t1.tv_sec - t0.tv_sec) * 1e3 + (t1.tv_nsec - t0.tv_nsec) / 1e6;
    }
    auto t0 = std::chrono::steady_clock::now();
    fn();
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  };
  if (gCpuTime) {
    // One side after the other: OpenBLAS's workers spin for a while after a
    // call, and that CPU time must not land in etac's samples.
    for (int r = 0; r < repeat; ++r) a.push_back(ms(f));
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    for (int r = 0; r < repeat; ++r) b.push_back(ms(g));
  } else {
    for (int r = 0; r < repeat; ++r) {
      a.push_back(ms(f));
      b.push_back(ms(g));
    }
  }
  std::sort(a.begin(), a.end());
  std::sort(b.begin(), b.end());
  return {a, b};
}

std::vector<halide_dimension_t> denseDims(const std::vector<int64_t> &shape) {
  std::vector<halide_dimension_t> dims;
  int stride = 1;
  for (size_t a = shape.size(); a-- > 0;) {
    dims.push_back({0, static_cast<int32_t>(shape[a]), stride, 0});
    stride *= static_cast<int>(shape[a]);
  }
  return dims;
}

Halide::Buffer<float> view(float *data, const std::vector<int64_t> &shape) {
  std::vector<halide_dimension_t> dims = denseDims(shape);
  return Halide::Buffer<float>(data, static_cast<int>(dims.size()), dims.data());
}

// An operand as bound: f32, or bf16 where the kernel packs its weights so.
Halide::Buffer<> view(Tensor &t) {
  std::vector<halide_dimension_t> dims = denseDims(t.shape());
  halide_type_t type =
      t.dtype() == DType::BF16 ? halide_type_t(halide_type_bfloat, 16) : halide_type_of<float>();
  return Halide::Buffer<>(type, t.raw(), static_cast<int>(dims.size()), dims.data());
}

int gThreads = 1;  // --threads, for the baseline's SiLU
std::string dumpDir;
// --precision bf16: the kernels as `etac compile --precision bf16` builds
// them (bf16 weights and products, vdpbf16ps where the host has it).
codegen::Precision gPrecision = codegen::Precision::FP32;

// The largest |etac - baseline| accepted, relative to the largest |baseline|
// (at least 1): bf16 rounds the operands of every product (2^-9 each).
double tolerance() {
  return gPrecision == codegen::Precision::BF16 ? 2e-2 : 1e-4;
}

codegen::KernelOptions benchOptions() {
  codegen::KernelOptions opts;
  opts.target = codegen::parseTargetSpec("host");
  opts.precision = gPrecision;
  return opts;
}
std::map<std::string, int> gKnobs;  // --knob NAME=V: schedule knobs set for every kernel that has them
std::set<std::string> gKnobsUsed, gKnobsSeen;  // --knob names some kernel had; all knobs the kernels had

// The op's kernel, with the --knob values it has (the rest at their defaults).
std::optional<codegen::HalideKernel> kernelFor(const Op &op, const codegen::KernelOptions &opts) {
  std::optional<codegen::HalideKernel> k = codegen::makeKernel(op, opts);
  if (!k || gKnobs.empty()) return k;
  for (const codegen::Knob &knob : k->knobs) {
    gKnobsSeen.insert(knob.name);
    if (gKnobs.count(knob.name)) gKnobsUsed.insert(knob.name);
  }
  codegen::TunedSchedule tuned;
  for (const codegen::Knob &knob : k->knobs)
    if (gKnobs.count(knob.name)) tuned.knobs[knob.name] = gKnobs.at(knob.name);
  if (tuned.knobs.empty()) return k;
  static codegen::ScheduleDatabase db;
  db.kernels[k->scheduleKey] = tuned;
  codegen::KernelOptions withKnobs = opts;
  withKnobs.schedules = &db;
  return codegen::makeKernel(op, withKnobs);
}

int run(const Shape &s, int repeat) {
  std::mt19937 rng(42);
  std::normal_distribution<float> nd(0.f, 1.f);
  const int64_t rows = s.batch * s.m;
  Tensor a(DType::F32,
           s.batch > 1 ? std::vector<int64_t>{s.batch, s.m, s.k} : std::vector<int64_t>{s.m, s.k}),
      w(DType::F32, {s.k, s.n});
  for (int64_t i = 0; i < a.numel(); ++i) a.data<float>()[i] = nd(rng);
  for (int64_t i = 0; i < w.numel(); ++i) w.data<float>()[i] = nd(rng) / std::sqrt(float(s.k));

  // SwiGLU: w is Wg, wu Wu, wd Wd (back to k columns).
  Tensor wu(DType::F32, {s.k, s.n}), wd(DType::F32, {s.n, s.k});
  if (s.swiglu) {
    for (int64_t i = 0; i < wu.numel(); ++i) wu.data<float>()[i] = nd(rng) / std::sqrt(float(s.k));
    for (int64_t i = 0; i < wd.numel(); ++i) wd.data<float>()[i] = nd(rng) / std::sqrt(float(s.n));
  }
  int64_t cols = s.swiglu ? s.k : s.n;
  Graph g;
  TensorType xt = a.type();
  if (gDynamicRows) xt.dims[xt.rank() - 2] = Dim::symbol("rows");
  std::vector<Value *> operands = {g.addInput("x", xt)};
  std::vector<Tensor *> values = {&a, &w};
  if (s.swiglu) values = {&a, &w, &wu, &wd};
  for (size_t i = 1; i < values.size(); ++i)
    operands.push_back(
        g.addOp("Constant", {}, {{"value", *values[i]}}, {{"w" + std::to_string(i), values[i]->type()}})
            ->output());
  Op *op = g.addOp(s.swiglu ? "SwiGLU" : "Linear", operands, {}, {{"y", TensorType::unranked(DType::F32)}});
  op->output()->type = inferOpTypes(*op).at(0);
  codegen::KernelOptions opts = benchOptions();
  std::optional<codegen::HalideKernel> k = kernelFor(*op, opts);
  if (!k) {
    std::fprintf(stderr, "etac_gemm_bench: no Linear kernel\n");
    return 1;
  }
  // Weights bound as the compiler stores them: packed where the kernel says.
  std::vector<Tensor> bound;
  for (size_t i = 0; i < values.size(); ++i) {
    bound.push_back(*values[i]);
    for (const codegen::PackedOperand &pk : k->packed)
      if (pk.operand == i) bound.back() = pk.pack(*values[i]);
  }
  for (size_t i = 0; i < bound.size(); ++i) k->params.at(i).set(view(bound[i]));
  std::vector<float> ce(rows * cols), cb(rows * cols), gate, up;
  if (s.swiglu) gate.resize(rows * s.n), up.resize(rows * s.n);
  Halide::Buffer<float> out =
      s.batch > 1 ? view(ce.data(), {s.batch, s.m, cols}) : view(ce.data(), {s.m, cols});
  if (!dumpDir.empty()) {
    std::string base = dumpDir + "/linear_" + (s.batch > 1 ? std::to_string(s.batch) + "x" : std::string()) +
                       std::to_string(s.m) + "x" + std::to_string(s.k) + "x" + std::to_string(s.n);
    k->pipeline.compile_to_assembly(base + ".s", k->arguments, "linear", opts.target);
    k->pipeline.compile_to_lowered_stmt(base + ".stmt", k->arguments, Halide::Text, opts.target);
  }
  k->pipeline.compile_jit(opts.target);
  auto [te, tb] = timeBoth(
      [&] { k->pipeline.realize(Halide::Realization({out}), opts.target); },
      [&] {
        if (!s.swiglu) {
          cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, int(rows), int(s.n), int(s.k), 1.f,
                      a.data<float>(), int(s.k), w.data<float>(), int(s.n), 0.f, cb.data(), int(s.n));
          return;
        }
        // gate and up, SiLU(gate) * up in place, then down.
        cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, int(rows), int(s.n), int(s.k), 1.f,
                    a.data<float>(), int(s.k), w.data<float>(), int(s.n), 0.f, gate.data(), int(s.n));
        cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, int(rows), int(s.n), int(s.k), 1.f,
                    a.data<float>(), int(s.k), wu.data<float>(), int(s.n), 0.f, up.data(), int(s.n));
        siluTimes(gate, up, gThreads);
        cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, int(rows), int(s.k), int(s.n), 1.f,
                    gate.data(), int(s.n), wd.data<float>(), int(s.k), 0.f, cb.data(), int(s.k));
      },
      repeat);
  double etacMs = median(te), blasMs = median(tb);
  double err = 0, ref = 0;
  for (size_t i = 0; i < ce.size(); ++i)
    err = std::max<double>(err, std::abs(ce[i] - cb[i])), ref = std::max<double>(ref, std::abs(cb[i]));
  double gflop = (s.swiglu ? 6.0 : 2.0) * double(rows) * double(s.k) * double(s.n) / 1e9;
  std::string m = (s.batch > 1 ? std::to_string(s.batch) + "x" : std::string()) + std::to_string(s.m);
  std::printf("| %s%s | %lld | %lld | %.2f | %.1f (%.1f) | %.2f | %.1f (%.1f) | %.2f (%.2f) | %.1e |\n",
              s.swiglu ? "SwiGLU " : "", m.c_str(), (long long)s.k, (long long)s.n, etacMs,
              gflop / etacMs * 1e3, gflop / te[0] * 1e3, blasMs, gflop / blasMs * 1e3, gflop / tb[0] * 1e3,
              blasMs / etacMs, tb[0] / te[0], err / std::max(ref, 1e-30));
  std::fflush(stdout);
  if (err > tolerance() * std::max(ref, 1.0)) {
    std::fprintf(stderr, "etac_gemm_bench: %sx%lldx%lld: etac and OpenBLAS differ (max |diff| %g)\n",
                 m.c_str(), (long long)s.k, (long long)s.n, err);
    return 1;
  }
  std::fprintf(stderr, "  %sx%lldx%lld schedule: %s\n", m.c_str(), (long long)s.k, (long long)s.n,
               k->schedule.c_str());
  return 0;
}

// The Attention kernel's row: as run() for a Linear, with FLOPs counted as
// the products need them (4 L^2 D per head, causal: the keys up to each query).
int runAttention(const AttentionShape &s, int repeat) {
  std::mt19937 rng(7);
  std::normal_distribution<float> nd(0.f, 1.f);
  int64_t e = s.h * s.d;
  std::vector<Tensor> qkv(3, Tensor(DType::F32, {s.b, s.l, e}));
  for (Tensor &t : qkv)
    for (int64_t i = 0; i < t.numel(); ++i) t.data<float>()[i] = nd(rng);
  Graph g;
  std::vector<Value *> operands;
  for (const char *n : {"q", "k", "v"}) operands.push_back(g.addInput(n, qkv[0].type()));
  double scale = 1.0 / std::sqrt(double(s.d));
  Op *op = g.addOp("Attention", operands,
                   {{"heads", s.h}, {"scale", scale}, {"causal", int64_t(s.causal ? 1 : 0)}},
                   {{"y", TensorType::unranked(DType::F32)}});
  op->output()->type = inferOpTypes(*op).at(0);
  codegen::KernelOptions opts = benchOptions();
  std::optional<codegen::HalideKernel> k = kernelFor(*op, opts);
  if (!k) {
    std::fprintf(stderr, "etac_gemm_bench: no Attention kernel\n");
    return 1;
  }
  for (size_t i = 0; i < 3; ++i) k->params.at(i).set(view(qkv[i].data<float>(), qkv[i].shape()));
  std::vector<float> ce(s.b * s.l * e), cb(s.b * s.l * e);
  Halide::Buffer<float> out = view(ce.data(), {s.b, s.l, e});
  if (!dumpDir.empty()) {
    std::string base = dumpDir + "/attention_" + std::to_string(s.b) + "x" + std::to_string(s.l) + "x" +
                       std::to_string(s.h) + "x" + std::to_string(s.d) + (s.causal ? "_causal" : "");
    k->pipeline.compile_to_assembly(base + ".s", k->arguments, "attention", opts.target);
    k->pipeline.compile_to_lowered_stmt(base + ".stmt", k->arguments, Halide::Text, opts.target);
  }
  k->pipeline.compile_jit(opts.target);
  openblas_set_num_threads(1);  // the baseline's threads split the heads instead
  // The baseline's per-(batch, head) work, split over the threads; each
  // thread has its own score matrix. Operands are read in place (lda = H*D).
  std::vector<std::vector<float>> scores(size_t(gThreads), std::vector<float>(s.l * s.l));
  // Causal: per block of 64 queries only the keys up to the block's last
  // query (sgemm over [0, block end)), so the baseline does about the work
  // its FLOPs are counted with, as etac's tiles do.
  const int64_t qBlock = s.causal ? 64 : s.l;
  auto blasHead = [&](int64_t bh, std::vector<float> &p) {
    int64_t b = bh / s.h, h = bh % s.h, at = b * s.l * e + h * s.d;
    const float *q = qkv[0].data<float>() + at, *kk = qkv[1].data<float>() + at,
                *v = qkv[2].data<float>() + at;
    for (int64_t q0 = 0; q0 < s.l; q0 += qBlock) {
      int64_t rows = std::min(qBlock, s.l - q0), keys = s.causal ? q0 + rows : s.l;
      cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, int(rows), int(keys), int(s.d), float(scale),
                  q + q0 * e, int(e), kk, int(e), 0.f, p.data(), int(keys));
      for (int64_t i = 0; i < rows; ++i) {
        int64_t n = s.causal ? q0 + i + 1 : keys;
        Eigen::Map<Eigen::ArrayXf> row(p.data() + i * keys, Eigen::Index(n));
        row = (row - row.maxCoeff()).exp();
        row /= row.sum();
        std::fill(p.data() + i * keys + n, p.data() + (i + 1) * keys, 0.f);
      }
      cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, int(rows), int(s.d), int(keys), 1.f, p.data(),
                  int(keys), v, int(e), 0.f, cb.data() + at + q0 * e, int(e));
    }
  };
  // The baseline's threads are started per run (about 0.1 ms, next to runs
  // of several ms); OpenBLAS itself runs single-threaded inside them.
  auto [te, tb] = timeBoth([&] { k->pipeline.realize(Halide::Realization({out}), opts.target); },
                           [&] {
                             std::vector<std::thread> pool;
                             for (int t = 0; t < gThreads; ++t)
                               pool.emplace_back([&, t] {
                                 for (int64_t bh = t; bh < s.b * s.h; bh += gThreads) blasHead(bh, scores[t]);
                               });
                             for (std::thread &t : pool) t.join();
                           },
                           repeat);
  openblas_set_num_threads(gThreads);
  double etacMs = median(te), blasMs = median(tb);
  double err = 0, ref = 0;
  for (size_t i = 0; i < ce.size(); ++i)
    err = std::max<double>(err, std::abs(ce[i] - cb[i])), ref = std::max<double>(ref, std::abs(cb[i]));
  double keys = s.causal ? double(s.l + 1) / 2 : double(s.l);
  double gflop = 4.0 * double(s.b * s.h) * double(s.l) * keys * double(s.d) / 1e9;
  std::printf(
      "| Attention%s B=%lld H=%lld | L=%lld | D=%lld | %.2f | %.1f (%.1f) | %.2f | %.1f (%.1f) | %.2f (%.2f) "
      "| "
      "%.1e |\n",
      s.causal ? " causal" : "", (long long)s.b, (long long)s.h, (long long)s.l, (long long)s.d, etacMs,
      gflop / etacMs * 1e3, gflop / te[0] * 1e3, blasMs, gflop / blasMs * 1e3, gflop / tb[0] * 1e3,
      blasMs / etacMs, tb[0] / te[0], err / std::max(ref, 1e-30));
  std::fflush(stdout);
  if (err > tolerance() * std::max(ref, 1.0)) {
    std::fprintf(stderr,
                 "etac_gemm_bench: attention: etac and the OpenBLAS baseline differ (max |diff| %g)\n", err);
    return 1;
  }
  std::fprintf(stderr, "  attention schedule: %s\n", k->schedule.c_str());
  return 0;
}

}  // namespace

// --peak: the machine's f32 FMA rate, measured rather than derived from a
// clock a VM may not report (this Zen 5 guest shows its 2.1 GHz base, not
// the clock it runs at): per thread, 24 independent accumulator vectors of
// the host's width (12 on AVX2), each updated by a multiply-add per step
// (enough chains to cover the FMA latency on two units), T threads in
// parallel. Prints
// "peak G" (GFLOP/s, the best of --repeat runs: the peak is what the
// machine can do) to stdout.
int runPeak(int repeat) {
  codegen::KernelOptions opts = benchOptions();
  // 24 accumulators fit AVX-512's and NEON's 32 vector registers; AVX2
  // (and SSE) have 16, so 12 there, which still cover the FMA latency.
  const codegen::TargetFamily family = codegen::targetFamily(opts.target);
  const int lanes = opts.target.natural_vector_size<float>(), steps = 1 << 20,
            chains = family == codegen::TargetFamily::X86Avx512 || family == codegen::TargetFamily::Arm64Neon
                         ? 24
                         : 12;
  Halide::Var l("l"), c("c"), t("t");
  Halide::RDom r(0, steps, "step");
  Halide::Func chain("chain"), acc("acc");
  chain(l, c, t) = Halide::cast<float>(l + c + t) * 1e-3f;
  // x * a + b with a just below 1: the values stay finite over any steps
  // (the step's select names r for the loop and simplifies away).
  chain(l, c, t) = chain(l, c, t) * Halide::select(r.x >= 0, 0.999999f, 1.f) + 1e-7f;
  acc(l, c, t) = chain(l, c, t);
  acc.bound(l, 0, lanes).bound(c, 0, chains).parallel(t);
  // The chains of one thread in registers: a fixed block at the thread.
  chain.compute_at(acc, t).bound_extent(l, lanes).bound_extent(c, chains).vectorize(l).unroll(c);
  chain.update().reorder(l, c, r).vectorize(l).unroll(c);
  acc.compile_jit(opts.target);
  Halide::Buffer<float> out(lanes, chains, gThreads);
  double best = 1e30;
  for (int i = 0; i < repeat + 1; ++i) {  // the first run is a warm-up
    auto t0 = std::chrono::steady_clock::now();
    acc.realize(out);
    double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (i > 0) best = std::min(best, s);
  }
  for (size_t i = 0; i < out.number_of_elements(); ++i)
    if (!std::isfinite(out.data()[i])) {
      std::fprintf(stderr, "etac_gemm_bench: --peak: the accumulators are not finite\n");
      return 1;
    }
  double flops = 2.0 * lanes * chains * double(steps) * gThreads;
  std::printf("peak %.1f\n", flops / best / 1e9);
  return 0;
}

int main(int argc, char **argv) {
  // OpenBLAS's workers spin for about 2^28 cycles after each call (its
  // default THREAD_TIMEOUT), on the cores the next etac call runs on: whole
  // rows of etac timings came out at half speed (SwiGLU 448x1024x2816 median
  // 214 GFLOP/s, best 419, Zen 5 host). OpenBLAS reads the timeout when it
  // loads, so the process starts again with the shortest (2^4 cycles) unless
  // the caller chose one. OpenBLAS's own rates did not change (within 1 %).
  if (!std::getenv("OPENBLAS_THREAD_TIMEOUT")) {
    setenv("OPENBLAS_THREAD_TIMEOUT", "4", 1);
    execv("/proc/self/exe", argv);
    std::perror("etac_gemm_bench: execv /proc/self/exe");
    return 1;
  }
  // A generated library serves its kernels' buffers from slabs allocated at
  // construction (runtime/Scratch.h); the JIT kernels here use malloc. Keep
  // freed blocks in the heap, so that the timed runs do not fault in fresh
  // pages for each megabyte-sized buffer (kernel time on this VM, 4x the
  // ViT attention kernel's own).
  mallopt(M_MMAP_THRESHOLD, 1 << 30);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  int threads = 0, repeat = 10;
  bool peak = false;
  std::vector<Shape> shapes;
  std::vector<AttentionShape> attention;
  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    if (arg == "--dump" && i + 1 < argc) {
      dumpDir = argv[++i];
      std::error_code ec;
      std::filesystem::create_directories(dumpDir, ec);
      if (ec) {
        std::fprintf(stderr, "etac_gemm_bench: --dump %s: %s\n", dumpDir.c_str(), ec.message().c_str());
        return 1;
      }
      continue;
    }
    if (arg == "--precision" && i + 1 < argc) {
      std::string p = argv[++i];
      if (p != "fp32" && p != "bf16") {
        std::fprintf(stderr, "etac_gemm_bench: --precision %s: expected fp32 or bf16\n", p.c_str());
        return 1;
      }
      gPrecision = p == "bf16" ? codegen::Precision::BF16 : codegen::Precision::FP32;
      continue;
    }
    if (arg == "--cpu-time") {
      gCpuTime = true;
      continue;
    }
    if (arg == "--cold") {
      gCold = true;
      continue;
    }
    if (arg == "--dynamic-rows") {
      gDynamicRows = true;
      continue;
    }
    if (arg == "--peak") {
      peak = true;
      continue;
    }
    if (arg == "--knob" && i + 1 < argc) {
      std::string kv = argv[++i];
      size_t eq = kv.find('=');
      if (eq == std::string::npos || eq == 0) {
        std::fprintf(stderr, "etac_gemm_bench: --knob '%s' is not NAME=VALUE\n", kv.c_str());
        return 2;
      }
      gKnobs[kv.substr(0, eq)] = std::atoi(kv.c_str() + eq + 1);
      continue;
    }
    if ((arg == "--threads" || arg == "--repeat") && i + 1 < argc) {
      (arg == "--threads" ? threads : repeat) = std::max(1, std::atoi(argv[++i]));
      continue;
    }
    if (arg.rfind("attn:", 0) == 0) {
      AttentionShape a{};
      char causal[16] = "";
      int got = std::sscanf(arg.c_str() + 5, "%ld,%ld,%ld,%ld,%15s", &a.b, &a.l, &a.h, &a.d, causal);
      a.causal = std::string(causal) == "causal";
      if (got < 4 || a.b < 1 || a.l < 1 || a.h < 1 || a.d < 1 || (got == 5 && !a.causal)) {
        std::fprintf(stderr, "etac_gemm_bench: '%s' is not attn:B,L,H,D[,causal]\n", arg.c_str());
        return 2;
      }
      attention.push_back(a);
      continue;
    }
    Shape s{};
    s.swiglu = arg.rfind("swiglu:", 0) == 0;
    if (s.swiglu) arg = arg.substr(7);
    bool batched = std::sscanf(arg.c_str(), "%ldx%ld,%ld,%ld", &s.batch, &s.m, &s.k, &s.n) == 4;
    if (!batched) s.batch = 1;
    if ((!batched && std::sscanf(arg.c_str(), "%ld,%ld,%ld", &s.m, &s.k, &s.n) != 3) || s.batch < 1 ||
        s.m < 1 || s.k < 1 || s.n < 1) {
      std::fprintf(
          stderr,
          "etac_gemm_bench: '%s' is not [Bx]M,K,N (usage: etac_gemm_bench [--threads T] [--repeat N] "
          "[--dump DIR] [Bx]M,K,N ...)\n",
          arg.c_str());
      return 2;
    }
    shapes.push_back(s);
  }
  if (shapes.empty() && attention.empty() && !peak) {
    std::fprintf(stderr,
                 "usage: etac_gemm_bench [--threads T] [--repeat N] [--dump DIR] [--knob NAME=V ...] "
                 "[--cpu-time] [--cold] "
                 "[--dynamic-rows] [--precision fp32|bf16] --peak | "
                 "[Bx]M,K,N|swiglu:[Bx]M,K,F|attn:B,L,H,D[,causal] ...\n");
    return 2;
  }
  gThreads = threads > 0 ? threads : int(std::max(1u, std::thread::hardware_concurrency()));
  if (threads > 0) {
    // Halide's JIT thread pool reads HL_NUM_THREADS when it starts.
    setenv("HL_NUM_THREADS", std::to_string(threads).c_str(), 1);
    openblas_set_num_threads(threads);
  }
  if (peak) return runPeak(repeat);
  std::printf(
      "| M | K | N | etac ms | etac GFLOP/s (best) | OpenBLAS ms | OpenBLAS GFLOP/s (best) | etac / OpenBLAS "
      "(best) | max rel diff |\n|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
  for (const Shape &s : shapes)
    if (int rc = run(s, repeat)) return rc;
  for (const AttentionShape &a : attention)
    if (int rc = runAttention(a, repeat)) return rc;
  for (const auto &[name, value] : gKnobs)
    if (!gKnobsUsed.count(name)) {  // a misspelt knob would otherwise pass for the default's numbers
      std::string seen;
      for (const std::string &n : gKnobsSeen) seen += (seen.empty() ? "" : ", ") + n;
      std::fprintf(stderr, "etac_gemm_bench: no kernel has the knob '%s' (their knobs: %s)\n", name.c_str(),
                   seen.c_str());
      return 2;
    }
  return 0;
}
