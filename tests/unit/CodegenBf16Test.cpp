// The bf16 products (KernelOptions::precision = BF16, docs/precision.md):
// Linear with constant weights JIT-compiled for the host must equal, up to
// f32 summation order (1e-5), the reference evaluator on x and W rounded to
// bf16 (to nearest even) - so the kernel rounds both, and rounds as
// floatToBf16 does. Both kernel forms are run: the k-pair layout that lowers
// to vdpbf16ps (targets with avx512_sapphirerapids, where the host has
// AVX512-BF16) and the widening one (AVX-512 / AVX2 without it). SwiGLU also
// rounds its hidden activations, so it is checked against the fp32 evaluator
// within bf16's error (2e-2). The packed weights must be bf16. Attention's
// two products (QK^T, PV) run as vdpbf16ps where the target has it (within
// 2e-2 of the fp32 evaluator, and not equal to it); elsewhere, and for
// tiles of other than 4, 8 or 16 queries, they stay f32 (the evaluator's
// numbers up to summation order).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "HalideView.h"
#include "OpTestUtil.h"
#include "etac/codegen/Kernel.h"

namespace etac::test {
namespace {

Tensor roundedToBf16(const Tensor &t) {
  Tensor r(DType::F32, t.shape());
  for (int64_t i = 0; i < t.numel(); ++i) r.data<float>()[i] = bf16ToFloat(floatToBf16(t.data<float>()[i]));
  return r;
}

// Host features from CPUID (avx512_sapphirerapids only with AVX512-BF16),
// as etac compile's --target host takes them.
bool hostHasBf16() {
  Halide::Target h = Halide::get_host_target();
  return h.has_feature(Halide::Target::AVX512_SapphireRapids) && __builtin_cpu_supports("avx512bf16");
}

// The op `kind` over x (an input) and the constant weights, its kernel at
// bf16 for `target`, run on x; returns the result and the kernel.
Tensor runBf16(const std::string &kind, const Tensor &x, const std::vector<Tensor> &weights,
               const Halide::Target &target, const Ints &outShape, codegen::HalideKernel *kernel,
               const Attrs &attrs = {}) {
  Graph g;
  std::vector<Value *> vs = {g.addInput("x", x.type())};
  for (const Tensor &w : weights)
    vs.push_back(g.addOp("Constant", {}, {{"value", w}}, {{"c", w.type()}})->output());
  Op *op = g.addOp(kind, vs, attrs, {{"r", TensorType::unranked(DType::F32)}});
  op->output()->type = inferOpTypes(*op).at(0);
  codegen::KernelOptions opts;
  opts.target = target;
  opts.precision = codegen::Precision::BF16;
  std::optional<codegen::HalideKernel> k = codegen::makeKernel(*op, opts);
  EXPECT_TRUE(k);
  std::vector<Tensor> bound = {x};
  for (size_t i = 0; i < weights.size(); ++i) {
    bound.push_back(weights[i]);
    for (const codegen::PackedOperand &pk : k->packed)
      if (pk.operand == i + 1) {
        EXPECT_EQ(pk.dtype, DType::BF16) << pk.layout;
        bound.back() = pk.pack(weights[i]);
        EXPECT_EQ(bound.back().shape(), pk.shape);
      }
  }
  EXPECT_EQ(k->params.size(), bound.size());
  for (size_t i = 0; i < bound.size(); ++i) k->params.at(i).set(view(bound[i]));
  Tensor out(DType::F32, outShape);
  std::vector<Halide::Buffer<>> obs = {view(out)};
  Halide::Realization rz(obs);
  k->pipeline.realize(rz, target);
  *kernel = *k;
  return out;
}

Tensor reference(const std::string &kind, const Tensor &x, const std::vector<Tensor> &weights,
                 const Attrs &attrs = {}) {
  Graph g;
  std::vector<Value *> vs = {g.addInput("x", x.type())};
  for (const Tensor &w : weights) vs.push_back(g.addInput("w" + std::to_string(vs.size()), w.type()));
  Op *op = g.addOp(kind, vs, attrs, {{"r", TensorType::unranked(DType::F32)}});
  op->output()->type = inferOpTypes(*op).at(0);
  std::vector<const Tensor *> args = {&x};
  for (const Tensor &w : weights) args.push_back(&w);
  return evaluateOp(*op, args).at(0);
}

std::vector<Halide::Target> bf16Targets() {
  std::vector<Halide::Target> ts;
  Halide::Target host = Halide::get_host_target();
  if (hostHasBf16()) ts.push_back(host.with_feature(Halide::Target::AVX512));  // vdpbf16ps
  if (host.has_feature(Halide::Target::AVX512_Skylake))
    ts.push_back(Halide::Target("x86-64-linux-avx-avx2-avx512-avx512_skylake-f16c-fma-sse41"));  // widened
  if (host.has_feature(Halide::Target::AVX2))
    ts.push_back(Halide::Target("x86-64-linux-avx-avx2-f16c-fma-sse41"));  // widened
  return ts;
}

TEST(CodegenBf16, LinearEqualsRoundedOperands) {
  std::vector<Halide::Target> targets = bf16Targets();
  if (targets.empty()) GTEST_SKIP() << "no x86 AVX2 host";
  struct Case {
    Ints x, w;
    bool bias;
  };
  for (const Case &c : {Case{{1, 37, 64}, {64, 96}, true}, Case{{2, 5, 34}, {34, 40}, false},
                        Case{{7, 33}, {33, 13}, true}, Case{{1, 120, 128}, {128, 344}, true},
                        // bf16 rows 4 KiB apart: 64x6 blocks on AVX-512 (matmulTiles)
                        Case{{1, 14, 2048}, {2048, 128}, true}}) {
    Tensor x = randn(c.x, 1), w = randn(c.w, 2), b = randn({c.w[1]}, 3);
    std::vector<Tensor> ws = {w};
    if (c.bias) ws.push_back(b);
    Tensor ref =
        reference("Linear", roundedToBf16(x),
                  c.bias ? std::vector<Tensor>{roundedToBf16(w), b} : std::vector<Tensor>{roundedToBf16(w)});
    Tensor fp32 = reference("Linear", x, ws);
    for (const Halide::Target &t : targets) {
      codegen::HalideKernel k;
      Tensor got = runBf16("Linear", x, ws, t, ref.shape(), &k);
      double err = relativeError(got, ref), vsFp32 = relativeError(got, fp32);
      std::printf("  Linear %-14s %-34s vs bf16-rounded %.3g, vs fp32 %.3g  [%s]\n", ref.type().str().c_str(),
                  t.to_string().substr(0, 34).c_str(), err, vsFp32, k.schedule.substr(0, 60).c_str());
      EXPECT_LE(err, 1e-5) << k.key << " on " << t.to_string();
      EXPECT_LE(vsFp32, 2e-2) << k.key;
      bool pairs = k.key.find("pairs") != std::string::npos;
      EXPECT_EQ(pairs, codegen::hasBf16DotProduct(t) && c.w[0] % 2 == 0) << k.key;
    }
  }
}

TEST(CodegenBf16, SwiGLUWithinBf16Error) {
  std::vector<Halide::Target> targets = bf16Targets();
  if (targets.empty()) GTEST_SKIP() << "no x86 AVX2 host";
  Tensor x = randn({1, 29, 64}, 4), wg = randn({64, 96}, 5), wu = randn({64, 96}, 6), wd = randn({96, 64}, 7);
  Tensor ref = reference("SwiGLU", x, {wg, wu, wd});
  for (const Halide::Target &t : targets) {
    codegen::HalideKernel k;
    Tensor got = runBf16("SwiGLU", x, {wg, wu, wd}, t, ref.shape(), &k);
    double err = relativeError(got, ref);
    std::printf("  SwiGLU %s vs fp32 %.3g  [%s]\n", t.to_string().substr(0, 34).c_str(), err,
                k.schedule.c_str());
    EXPECT_LE(err, 2e-2) << k.key;
    EXPECT_GT(err, 1e-6) << "bf16 gave fp32's numbers: nothing was rounded";
  }
}

// The patch embedding (Conv with kernel = stride) runs as Linear's product:
// equal to the evaluator on bf16-rounded input and filters (the bias stays
// f32), as Linear is.
TEST(CodegenBf16, PatchEmbeddingEqualsRoundedOperands) {
  std::vector<Halide::Target> targets = bf16Targets();
  if (targets.empty()) GTEST_SKIP() << "no x86 AVX2 host";
  Attrs attrs{{"kernel_shape", Ints{14, 14}}, {"strides", Ints{14, 14}}};
  Tensor x = randn({2, 3, 28, 42}, 31), w = randn({40, 3, 14, 14}, 32), b = randn({40}, 33);
  Tensor ref = reference("Conv", roundedToBf16(x), {roundedToBf16(w), b}, attrs);
  for (const Halide::Target &t : targets) {
    codegen::HalideKernel k;
    Tensor got = runBf16("Conv", x, {w, b}, t, ref.shape(), &k, attrs);
    double err = relativeError(got, ref);
    std::printf("  Conv %s vs bf16-rounded %.3g  [%s]\n", t.to_string().substr(0, 34).c_str(), err,
                k.schedule.c_str());
    EXPECT_NE(k.schedule.find("matrix product"), std::string::npos) << k.schedule;
    EXPECT_LE(err, 1e-5) << k.key;
  }
}

// Attention over inputs q, k, v (and RoPE positions and frequencies when
// `rope`) compiled at bf16 for `target`, and the fp32 evaluator's result.
struct AttentionRun {
  Tensor got, ref;
  codegen::HalideKernel kernel;
};
// headTasks >= 0: the knob head_tasks set to it (a schedule database).
AttentionRun runAttention(int64_t b, int64_t lq, int64_t lk, int64_t heads, int64_t kvHeads, int64_t d,
                          bool causal, bool rope, const Halide::Target &target, int headTasks = -1) {
  std::vector<Tensor> ins = {randn({b, lq, heads * d}, 11), randn({b, lk, kvHeads * d}, 12),
                             randn({b, lk, kvHeads * d}, 13)};
  if (rope) {
    Ints pos(lq);
    for (int64_t i = 0; i < lq; ++i) pos[i] = 2 * i + 1;
    Floats f(d / 2);
    for (int64_t i = 0; i < d / 2; ++i) f[i] = std::pow(10000.f, -2.f * i / d);
    ins.push_back(i64s(pos));
    ins.push_back(f32s({d / 2}, f));
  }
  Graph g;
  std::vector<Value *> vs;
  for (size_t i = 0; i < ins.size(); ++i) {
    if (i == 3) vs.push_back(nullptr);  // no mask
    vs.push_back(g.addInput("in" + std::to_string(i), ins[i].type()));
  }
  Op *op = g.addOp("Attention", vs,
                   {{"heads", heads},
                    {"kv_heads", kvHeads},
                    {"scale", 1.0 / std::sqrt(double(d))},
                    {"causal", int64_t(causal)}},
                   {{"r", TensorType::unranked(DType::F32)}});
  op->output()->type = inferOpTypes(*op).at(0);
  std::vector<const Tensor *> args;
  for (size_t i = 0; i < ins.size(); ++i) {
    if (i == 3) args.push_back(nullptr);
    args.push_back(&ins[i]);
  }
  AttentionRun r;
  r.ref = evaluateOp(*op, args).at(0);
  codegen::KernelOptions opts;
  opts.target = target;
  opts.precision = codegen::Precision::BF16;
  std::optional<codegen::HalideKernel> k = codegen::makeKernel(*op, opts);
  EXPECT_TRUE(k);
  codegen::ScheduleDatabase db;
  if (k && headTasks >= 0) {
    db.path = "test.json";
    db.kernels[k->scheduleKey].knobs["head_tasks"] = headTasks;
    opts.schedules = &db;
    k = codegen::makeKernel(*op, opts);
    EXPECT_TRUE(k && k->tuned);
  }
  EXPECT_EQ(k->params.size(), ins.size());
  for (size_t i = 0; i < ins.size(); ++i) k->params.at(i).set(view(ins[i]));
  r.got = Tensor(DType::F32, r.ref.shape());
  std::vector<Halide::Buffer<>> obs = {view(r.got)};
  Halide::Realization rz(obs);
  k->pipeline.realize(rz, target);
  r.kernel = *k;
  return r;
}

// Each task split (head_tasks 0, 1, 2: the bf16 copies of k and v made as
// passes of their own or in per-head tasks) within bf16's error.
TEST(CodegenBf16, AttentionTaskSplitsWithinBf16Error) {
  std::vector<Halide::Target> targets = bf16Targets();
  if (targets.empty()) GTEST_SKIP() << "no x86 AVX2 host";
  bool ran = false;
  for (const Halide::Target &t : targets) {
    if (!codegen::hasBf16DotProduct(t)) continue;
    ran = true;
    for (int tasks : {0, 1, 2}) {
      AttentionRun r = runAttention(1, 37, 37, 4, 2, 32, true, true, t, tasks);
      double err = relativeError(r.got, r.ref);
      std::printf("  Attention head_tasks=%d vs fp32 %.3g  [%s]\n", tasks, err, r.kernel.schedule.c_str());
      EXPECT_NE(r.kernel.schedule.find("vdpbf16ps"), std::string::npos) << r.kernel.key;
      EXPECT_LE(err, 2e-2) << r.kernel.key;
      EXPECT_GT(err, 1e-6) << "bf16 gave fp32's numbers: nothing was rounded";
    }
  }
  if (!ran) GTEST_SKIP() << "no target with bf16 dot products (AVX512-BF16) among the host's";
}

TEST(CodegenBf16, AttentionProductsWithinBf16Error) {
  std::vector<Halide::Target> targets = bf16Targets();
  if (targets.empty()) GTEST_SKIP() << "no x86 AVX2 host";
  struct Case {
    int64_t b, lq, lk, heads, kvHeads, d;
    bool causal, rope;
  };
  for (const Case &c : {Case{2, 32, 32, 2, 2, 16, false, false},    // ViT
                        Case{1, 37, 37, 4, 2, 32, true, true},      // LLM: causal, RoPE, GQA, a partial tile
                        Case{1, 8, 13, 2, 2, 16, false, false},     // cross-attention: keys past Lk masked
                        Case{32, 3, 3, 2, 2, 16, false, false}}) {  // temporal: a 4-key block, one masked
    for (const Halide::Target &t : targets) {
      AttentionRun r = runAttention(c.b, c.lq, c.lk, c.heads, c.kvHeads, c.d, c.causal, c.rope, t);
      double err = relativeError(r.got, r.ref);
      bool dot = codegen::hasBf16DotProduct(t) && c.lq > 3;
      std::printf("  Attention lq %lld lk %lld %-34s vs fp32 %.3g  [%s]\n", (long long)c.lq, (long long)c.lk,
                  t.to_string().substr(0, 34).c_str(), err, r.kernel.schedule.c_str());
      EXPECT_EQ(r.kernel.schedule.find("vdpbf16ps") != std::string::npos, dot) << r.kernel.key;
      if (dot) {
        EXPECT_LE(err, 2e-2) << r.kernel.key;
        EXPECT_GT(err, 1e-6) << "bf16 gave fp32's numbers: nothing was rounded";
      } else {
        EXPECT_LE(err, 1e-5) << r.kernel.key;
      }
    }
  }
}

}  // namespace
}  // namespace etac::test
