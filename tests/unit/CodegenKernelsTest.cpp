// The Halide kernels (codegen/lib/kernels) against the reference evaluator:
// each test builds one op, JIT-compiles its kernel for the host, runs it on
// random inputs and compares with evaluateOp (max|diff| / max|ref| <= 1e-5);
// one configuration per op is also cross-compiled for AVX-512 and ARM64.
#include <gtest/gtest.h>
#include <unistd.h>

#include <climits>
#include <cstdio>
#include <filesystem>
#include <map>
#include <random>

#include "HalideView.h"
#include "OpTestUtil.h"
#include "ScratchBound.h"
#include "etac/codegen/Kernel.h"

namespace etac::test {
namespace {

using codegen::HalideKernel;
using codegen::KernelOptions;

// An operand: its IR type (may be symbolic), its value, and whether it is a
// Constant op of the graph (Slice bounds, axes) rather than a graph input.
struct In {
  TensorType type;
  Tensor value;
  bool constant = false;
  bool absent = false;
};
In input(Tensor t) {
  return {t.type(), t};
}
In input(TensorType type, Tensor t) {
  return {std::move(type), std::move(t)};
}
In constant(Tensor t) {
  return {t.type(), t, true};
}
In absent() {
  return {TensorType::unranked(DType::F32), Tensor(), false, true};
}

Tensor ints(Ints shape, const Ints &v) {
  return tensor<int64_t>(DType::I64, std::move(shape), v);
}

struct OneOp {
  Graph g;
  Op *op = nullptr;
  std::vector<const Tensor *> args;
};

std::unique_ptr<OneOp> build(const std::string &kind, const std::vector<In> &ins, Attrs attrs) {
  auto o = std::make_unique<OneOp>();
  std::vector<Value *> vs;
  for (const In &in : ins) {
    if (in.absent) {
      vs.push_back(nullptr);
      o->args.push_back(nullptr);
      continue;
    }
    if (in.constant)
      vs.push_back(o->g.addOp("Constant", {}, {{"value", in.value}}, {{"c", in.type}})->output());
    else
      vs.push_back(o->g.addInput("x" + std::to_string(vs.size()), in.type));
    o->args.push_back(&in.value);
  }
  o->op = o->g.addOp(kind, vs, std::move(attrs), {{"r", TensorType::unranked(DType::F32)}});
  o->op->output()->type = inferOpTypes(*o->op).at(0);
  return o;
}

// Runs the kernel of `kind` on `ins` and checks it against the evaluator;
// with `cross`, also compiles it for AVX-512 and ARM64. `jit` overrides the
// host target (an AVX2 target runs the AVX2 schedule on an AVX-512 host).
void check(const std::string &kind, std::vector<In> ins, Attrs attrs = {}, bool cross = false,
           const char *jit = nullptr) {
  std::unique_ptr<OneOp> o = build(kind, ins, attrs);
  Tensor ref = evaluateOp(*o->op, o->args).at(0);
  KernelOptions opts;
  opts.target = Halide::get_jit_target_from_environment();
  if (jit) {
    Halide::Target t(jit);
    if (!opts.target.has_feature(Halide::Target::AVX2) && t.has_feature(Halide::Target::AVX2))
      GTEST_SKIP() << "the host lacks AVX2, which target " << jit << " needs";
    opts.target = t;
  }
  std::optional<HalideKernel> k = codegen::makeKernel(*o->op, opts);
  ASSERT_TRUE(k) << "no kernel for " << kind;
  // Packed operands (weights in the kernel's layout) are bound packed, as
  // the compiler stores them in weights.bin.
  size_t p = 0;
  std::vector<Tensor> packed;
  packed.reserve(ins.size());
  for (size_t i = 0; i < ins.size(); ++i) {
    if (ins[i].absent) continue;
    Tensor *t = &ins[i].value;
    for (const codegen::PackedOperand &pk : k->packed)
      if (pk.operand == i) {
        ASSERT_TRUE(ins[i].constant) << "operand " << i << " is packed but not a constant";
        packed.push_back(pk.pack(*t));
        EXPECT_EQ(packed.back().shape(), pk.shape);
        t = &packed.back();
      }
    k->params.at(p++).set(view(*t));
  }
  ASSERT_EQ(p, k->params.size());
  Tensor out(ref.dtype(), ref.shape());
  Halide::Buffer<> ob = view(out);
  std::vector<Halide::Buffer<>> obs = {ob};
  Halide::Realization rz(obs);
  k->pipeline.realize(rz, opts.target);
  double err = relativeError(out, ref);
  std::printf("  %-18s %-40s max rel err %.3g  [%s]\n", kind.c_str(), o->op->output()->type.str().c_str(),
              err, k->schedule.c_str());
  EXPECT_LE(err, 1e-5) << k->key;
  if (!cross) return;
  // One folder per test process: ctest runs the kernel tests in parallel,
  // and two of them compile the same op kind.
  auto dir = std::filesystem::temp_directory_path() / ("etac-kernel-cross-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  for (const char *t : {"x86-64-linux-avx512_skylake", "arm-64-linux"}) {
    KernelOptions xo;
    xo.target = Halide::Target(t).with_feature(Halide::Target::NoRuntime);
    std::optional<HalideKernel> xk = codegen::makeKernel(*o->op, xo);
    ASSERT_TRUE(xk);
    std::string file = (dir / (kind + "-" + t + ".o")).string();
    xk->pipeline.compile_to_object(file, xk->arguments, "k_" + kind, xo.target);
    EXPECT_GT(std::filesystem::file_size(file), 0u) << t;
    std::filesystem::remove(file);
  }
  std::filesystem::remove(dir);
}

TensorType dyn(Ints shape, size_t axis, const char *s = "n") {
  std::vector<Dim> d(shape.begin(), shape.end());
  d[axis] = Dim::symbol(s);
  return f32(d);
}

constexpr const char *kAvx2 = "x86-64-linux-avx-avx2-f16c-fma-sse41";

TEST(CodegenKernels, Linear) {
  check("Linear", {input(randn({7, 33}, 1)), input(randn({33, 13}, 2)), input(randn({13}, 3))}, {}, true);
  check("Linear", {input(randn({2, 5, 33}, 4)), input(randn({33, 40}, 5))});
  check("Linear", {input(dyn({1, 17, 64}, 1), randn({1, 17, 64}, 6)), input(randn({64, 128}, 7))});
  check("Linear", {input(randn({1, 120, 128}, 8)), input(randn({128, 344}, 9)), input(randn({344}, 10))});
  check("Linear", {input(randn({3, 4}, 11)), input(randn({4, 5}, 12))});
  check("Linear", {input(randn({3, 40, 16}, 13)), input(randn({16, 24}, 14)),
                   input(randn({24}, 15))});  // tiles x images
  // The AVX2 register blocking (16x6), run on the host.
  check("Linear", {input(randn({2, 5, 33}, 4)), input(randn({33, 40}, 5))}, {}, false, kAvx2);
  check("Linear", {input(dyn({1, 23, 64}, 1), randn({1, 23, 64}, 6)), input(randn({64, 24}, 7))}, {}, false,
        kAvx2);
}

// The epilogues (fuse-epilogue): the activation on the output block, packed
// weights and in place, as the evaluator applies the GELU / SiLU op.
TEST(CodegenKernels, LinearEpilogue) {
  Attrs gelu{{"activation", std::string("GELU")}, {"approximate", std::string("none")}};
  Attrs geluTanh{{"activation", std::string("GELU")}, {"approximate", std::string("tanh")}};
  Attrs quickGelu{{"activation", std::string("SiLU")}, {"alpha", 1.702}};
  check("Linear", {input(randn({3, 40, 16}, 1)), constant(randn({16, 72}, 2)), constant(randn({72}, 3))},
        gelu, true);
  check("Linear", {input(dyn({1, 23, 64}, 1), randn({1, 23, 64}, 4)), constant(randn({64, 24}, 5))},
        geluTanh);
  check("Linear", {input(randn({2, 5, 33}, 6)), input(randn({33, 40}, 7)), input(randn({40}, 8))}, quickGelu);
  check("Linear", {input(randn({2, 5, 33}, 6)), constant(randn({33, 40}, 7))},
        {{"activation", std::string("SiLU")}}, false, kAvx2);
}

// The residual epilogue (fuse-epilogue): r added to the output block, after
// the activation; packed and in-place weights, without a bias (absent
// operand 2), dynamic rows, a guarded column tail; SwiGLU likewise.
TEST(CodegenKernels, ResidualEpilogue) {
  Attrs gelu{{"activation", std::string("GELU")}, {"approximate", std::string("none")}};
  check("Linear",
        {input(randn({3, 40, 16}, 1)), constant(randn({16, 72}, 2)), constant(randn({72}, 3)),
         input(randn({3, 40, 72}, 4))},
        gelu, true);
  check("Linear", {input(dyn({1, 23, 64}, 1), randn({1, 23, 64}, 5)), constant(randn({64, 24}, 6)), absent(),
                   input(dyn({1, 23, 24}, 1), randn({1, 23, 24}, 7))});
  check("Linear", {input(randn({2, 5, 33}, 8)), input(randn({33, 40}, 9)), input(randn({40}, 10)),
                   input(randn({2, 5, 40}, 11))});
  check("Linear",
        {input(randn({7, 33}, 12)), constant(randn({33, 13}, 13)), absent(), input(randn({7, 13}, 14))}, {},
        false, kAvx2);
  check("SwiGLU", {input(dyn({1, 17, 32}, 1), randn({1, 17, 32}, 15)), constant(randn({32, 44}, 16)),
                   constant(randn({32, 44}, 17)), constant(randn({44, 24}, 18)),
                   input(dyn({1, 17, 24}, 1), randn({1, 17, 24}, 19))});
  check("SwiGLU",
        {input(randn({7, 16}, 20)), input(randn({16, 13}, 21)), input(randn({16, 13}, 22)),
         input(randn({13, 9}, 23)), input(randn({7, 9}, 24))},
        {}, true);
}

// Constant weights: packed into column panels [N/nr][K][nr] at compile time.
// Column counts below the vector, not a multiple of nr (guarded tail),
// dynamic rows, and one K x N large enough to be swept in L2 panels.
TEST(CodegenKernels, LinearPackedWeights) {
  check("Linear", {input(randn({7, 33}, 1)), constant(randn({33, 13}, 2)), constant(randn({13}, 3))}, {},
        true);
  check("Linear",
        {input(randn({1, 120, 128}, 8)), constant(randn({128, 344}, 9)), constant(randn({344}, 10))});
  check("Linear", {input(dyn({1, 17, 64}, 1), randn({1, 17, 64}, 6)), constant(randn({64, 128}, 7))});
  check("Linear", {input(dyn({1, 5, 64}, 1), randn({1, 5, 64}, 6)), constant(randn({64, 40}, 7))});
  check("Linear", {input(randn({3, 40, 16}, 13)), constant(randn({16, 24}, 14)), constant(randn({24}, 15))});
  check("Linear",
        {input(randn({1, 29, 1024}, 16)), constant(randn({1024, 1024}, 17)), constant(randn({1024}, 18))});
  check("Linear", {input(randn({2, 5, 33}, 4)), constant(randn({33, 40}, 5))}, {}, false, kAvx2);
  check("Linear", {input(randn({1, 29, 512}, 16)), constant(randn({512, 1000}, 17))}, {}, false, kAvx2);
}

// A register block's accumulators have a fixed size, but bounds inference
// gives their extents as lets; the kernels' lowering pass makes them literal
// so that Halide puts them on the stack: a Linear over several images calls
// no halide_malloc (before, it called it once per block). Where the last
// row tile of an image is shifted inwards, Halide could not prove the size
// at all (bench's ViT: 256 patches in tiles of 12): boundBlockRows fixes it.
// The reference is the lowered IR itself: the heap Allocates
// peakScratchBytes sums.
// dynamicRows: x's dim 1 is a symbol, up to xShape[1] rows.
uint64_t linearHeapBytes(const Ints &xShape, int64_t n, bool dynamicRows = false) {
  int64_t k = xShape.back();
  Tensor x = randn(xShape, 1);
  std::unique_ptr<OneOp> o = build("Linear",
                                   {dynamicRows ? input(dyn(xShape, 1), x) : input(x),
                                    constant(randn({k, n}, 2)), constant(randn({n}, 3))},
                                   {});
  KernelOptions opts;
  opts.target = Halide::Target("x86-64-linux-avx2-avx512-avx512_skylake-fma-f16c-sse41");
  std::optional<HalideKernel> kernel = codegen::makeKernel(*o->op, opts);
  EXPECT_TRUE(kernel);
  if (!kernel) return ~uint64_t(0);
  Halide::Internal::Stmt body;
  codegen::captureLoweredBody(kernel->pipeline, &body);
  Halide::Module m = kernel->pipeline.compile_to_module(kernel->arguments, "k", opts.target);
  std::vector<std::string> names;
  std::vector<std::vector<std::pair<int64_t, int64_t>>> extents;
  for (const Halide::Internal::LoweredFunc &f : m.functions())
    if (f.name == "k")
      for (const Halide::Internal::LoweredArgument &a : f.args) names.push_back(a.name);
  // The operands' shapes (the packed weights' as packed), then the result's.
  Ints out = xShape;
  out.back() = n;
  std::vector<Ints> shapes = {xShape, {k, n}, {n}, out};
  for (const codegen::PackedOperand &pk : kernel->packed) shapes.at(pk.operand) = pk.shape;
  for (size_t i = 0; i < shapes.size(); ++i) {
    extents.emplace_back();
    const Ints &shape = shapes[i];
    for (auto d = shape.rbegin(); d != shape.rend(); ++d) extents.back().push_back({*d, *d});
    // x and the result: rows from 1 (Halide dims count from the innermost).
    if (dynamicRows && (i == 0 || i == 3)) extents.back()[shape.size() - 2].first = 1;
  }
  std::optional<uint64_t> heap = codegen::peakScratchBytes(body, names, extents);
  EXPECT_TRUE(heap) << kernel->schedule;
  return heap ? *heap : ~uint64_t(0);
}

TEST(CodegenKernels, RegisterBlocksOnTheStack) {
  EXPECT_EQ(linearHeapBytes({4, 40, 64}, 96), 0u);
  EXPECT_EQ(linearHeapBytes({18, 256, 256}, 256), 0u);
  EXPECT_EQ(linearHeapBytes({1, 448, 1024}, 1024, true), 0u);
}

TEST(CodegenKernels, SwiGLU) {
  check("SwiGLU", {input(dyn({1, 17, 32}, 1), randn({1, 17, 32}, 1)), input(randn({32, 44}, 2)),
                   input(randn({32, 44}, 3)), input(randn({44, 24}, 4))});
  check("SwiGLU",
        {input(randn({7, 16}, 5)), input(randn({16, 13}, 6)), input(randn({16, 13}, 7)),
         input(randn({13, 9}, 8))},
        {}, true);
  check("SwiGLU",
        {input(randn({7, 16}, 5)), input(randn({16, 13}, 6)), input(randn({16, 13}, 7)),
         input(randn({13, 9}, 8))},
        {}, false, kAvx2);
  check("SwiGLU", {input(randn({2, 29, 16}, 9)), input(randn({16, 40}, 10)), input(randn({16, 40}, 11)),
                   input(randn({40, 16}, 12))});
}

TEST(CodegenKernels, SwiGLUPackedWeights) {
  check("SwiGLU", {input(dyn({1, 17, 32}, 1), randn({1, 17, 32}, 1)), constant(randn({32, 44}, 2)),
                   constant(randn({32, 44}, 3)), constant(randn({44, 24}, 4))});
  check("SwiGLU",
        {input(randn({7, 16}, 5)), constant(randn({16, 13}, 6)), constant(randn({16, 13}, 7)),
         constant(randn({13, 9}, 8))},
        {}, true);
  check("SwiGLU",
        {input(randn({2, 29, 16}, 9)), constant(randn({16, 40}, 10)), constant(randn({16, 40}, 11)),
         constant(randn({40, 16}, 12))},
        {}, false, kAvx2);
  // Panels on both products (2 * K x F and F x N beyond half of L2).
  check("SwiGLU", {input(randn({1, 30, 256}, 13)), constant(randn({256, 1400}, 14)),
                   constant(randn({256, 1400}, 15)), constant(randn({1400, 256}, 16))});
  // K = 768: on AVX-512, 12 activation rows exceed the L1 budget and 8 fit,
  // so the gate/up blocks are 48 x 8 (dynamic rows, fewer than 8 too).
  // 8-row gate/up blocks, 12-row down blocks: 12 and 21 rows are read
  // unclamped (wholeBlocks), 9 between the two and 5 below both clamped.
  for (int64_t rows : {21, 12, 9, 5})
    check("SwiGLU", {input(dyn({1, rows, 768}, 1), randn({1, rows, 768}, 17)), constant(randn({768, 96}, 18)),
                     constant(randn({768, 96}, 19)), constant(randn({96, 64}, 20))});
}

// The AVX-512 register block of the gate/up product, from the rule in
// matmulTiles: 48x8 when 12 activation rows of K floats exceed 32 KiB and 8
// fit, unless 48-column blocks leave a tail of F/32 or more; else 32x12.
// Compiled for AVX-512 (not run), so any host checks it.
TEST(CodegenKernels, SwiGLUBlocksFollowTheL1Rule) {
  auto blocks = [](int64_t k, int64_t f) {
    std::unique_ptr<OneOp> o =
        build("SwiGLU",
              {input(dyn({1, 30, k}, 1), randn({1, 30, k}, 1)), constant(randn({k, f}, 2)),
               constant(randn({k, f}, 3)), constant(randn({f, 64}, 4))},
              {});
    KernelOptions opts;
    opts.target = Halide::Target("x86-64-linux-avx512_skylake");
    std::optional<HalideKernel> k_ = codegen::makeKernel(*o->op, opts);
    EXPECT_TRUE(k_);
    return k_ ? k_->schedule : std::string();
  };
  EXPECT_NE(blocks(768, 96).find("gate/up register blocks 48x8"), std::string::npos);    // 36 KiB, 24 KiB
  EXPECT_NE(blocks(1024, 96).find("gate/up register blocks 48x8"), std::string::npos);   // 48 KiB, 32 KiB
  EXPECT_NE(blocks(512, 96).find("gate/up register blocks 32x12"), std::string::npos);   // 12 rows fit
  EXPECT_NE(blocks(1536, 96).find("gate/up register blocks 32x12"), std::string::npos);  // 8 do not fit
  EXPECT_NE(blocks(768, 128).find("gate/up register blocks 32x12"), std::string::npos);  // tail 16 of 128
}

// Rows a multiple of 4 KiB apart share one L1 set, so on AVX-512 a block
// takes at most 8 of them (matmulTiles): 64x6 where 4-vector blocks leave a
// small column tail, else 32x8; rows in two sets or more keep 32x12. The
// schedules are compiled for AVX-512 (any host); the blocks run against the
// evaluator where the host has AVX-512 (its own target), over images of 3
// rows fused with the next dim (the TFM's layout), 7 (not fused) and a
// dynamic count.
TEST(CodegenKernels, LinearBlocksAvoidOneL1Set) {
  auto schedule = [](std::vector<int64_t> x, int64_t n) {
    int64_t k = x.back();
    std::unique_ptr<OneOp> o = build("Linear", {input(randn(x, 1)), constant(randn({k, n}, 2))}, {});
    KernelOptions opts;
    opts.target = Halide::Target("x86-64-linux-avx512_skylake");
    std::optional<HalideKernel> kernel = codegen::makeKernel(*o->op, opts);
    EXPECT_TRUE(kernel);
    return kernel ? kernel->schedule : std::string();
  };
  EXPECT_NE(schedule({1, 448, 1024}, 1024).find("register block 64x6"), std::string::npos);
  EXPECT_NE(schedule({1536, 3, 1024}, 256).find("register block 64x6"), std::string::npos);
  EXPECT_NE(schedule({1, 448, 2048}, 512).find("register block 64x6"), std::string::npos);
  EXPECT_NE(schedule({1, 448, 1024}, 80).find("register block 32x8"), std::string::npos);    // tail 48 of 80
  EXPECT_NE(schedule({1, 448, 512}, 1024).find("register block 32x12"), std::string::npos);  // 2 sets
  EXPECT_NE(schedule({1, 448, 768}, 1024).find("register block 32x12"), std::string::npos);  // 4 sets
  check("Linear", {input(randn({5, 3, 1024}, 3)), constant(randn({1024, 128}, 4))});
  check("Linear", {input(randn({2, 7, 1024}, 5)), constant(randn({1024, 80}, 6)), input(randn({80}, 7))});
  // Dynamic rows: whole 6-row blocks read unclamped from 6 rows on.
  for (int64_t rows : {19, 6, 5})
    check("Linear",
          {input(dyn({1, rows, 1024}, 1), randn({1, rows, 1024}, 8)), constant(randn({1024, 64}, 9))});
}

// Parallel tasks are claimed in groups where they are small (about 4 MFLOP
// per claim while 32 claims remain): a ViT-sized Linear of K = N = 256 (381
// row tiles of 12 rows, 1.6 MFLOP each) in claims of 4, the last one short;
// an LLM-sized one (256-column panels of K = 768, 12-row tiles: 4.7 MFLOP)
// one by one.
TEST(CodegenKernels, SmallTasksAreClaimedInGroups) {
  auto schedule = [](int64_t rows, int64_t k, int64_t n) {
    std::unique_ptr<OneOp> o =
        build("Linear", {input(randn({1, rows, k}, 1)), constant(randn({k, n}, 2))}, {});
    KernelOptions opts;
    opts.target = Halide::Target("x86-64-linux-avx512_skylake");
    std::optional<HalideKernel> kernel = codegen::makeKernel(*o->op, opts);
    EXPECT_TRUE(kernel);
    return kernel ? kernel->schedule : std::string();
  };
  EXPECT_NE(schedule(4570, 256, 256).find("row tiles parallel, 4 tasks per claim"), std::string::npos);
  EXPECT_EQ(schedule(448, 768, 1024).find("per claim"), std::string::npos);
  // One row has no row tiles to claim: no knob for etac tune to try.
  {
    std::unique_ptr<OneOp> o =
        build("Linear", {input(randn({1, 256}, 1)), constant(randn({256, 256}, 2))}, {});
    KernelOptions opts;
    opts.target = Halide::Target("x86-64-linux-avx512_skylake");
    std::optional<HalideKernel> kernel = codegen::makeKernel(*o->op, opts);
    ASSERT_TRUE(kernel);
    for (const auto &knob : kernel->knobs) EXPECT_NE(knob.name, "group");
  }
  // The claims' tail (381 = 4 * 95 + 1 tasks) on the host, against the evaluator.
  check("Linear",
        {input(randn({1, 4570, 256}, 3)), constant(randn({256, 256}, 4)), constant(randn({256}, 5))});
}

// How Attention splits its tasks (knob head_tasks) and which copies of k and
// v it makes. On 2 threads, bench's LLM attention (448 keys, 16 heads of 64,
// rows 4 KiB apart) and its ViT attention (256 keys, 4 heads of 64, rows 1
// KiB apart: a score block's 16 keys in 4 L1 sets) run one task per (batch,
// kv head) with the copies made in the task. With too few heads per thread
// they fall back: the LLM to a task per (tile, head) (one batch's k and v,
// 3.7 MB, exceed half the assumed L2, 1 MiB on AVX-512) with v still
// copied (4 KiB), the ViT to a task per tile, reading k and v in place.
TEST(CodegenKernels, AttentionTasksAndCopies) {
  auto kernel = [](int64_t b, int64_t l, int64_t heads, int threads) {
    Tensor x = randn({b, l, heads * 64}, 1);
    std::unique_ptr<OneOp> o = build("Attention", {input(x), input(x), input(x)},
                                     {{"heads", heads}, {"scale", 0.125}, {"causal", int64_t(1)}});
    KernelOptions opts;
    opts.target = Halide::Target("x86-64-linux-avx512_skylake");
    opts.parallelism = threads;
    std::optional<HalideKernel> k = codegen::makeKernel(*o->op, opts);
    EXPECT_TRUE(k);
    return k ? *k : HalideKernel();
  };
  auto knob = [](const HalideKernel &k, const std::string &name) {
    for (const auto &kn : k.knobs)
      if (kn.name == name) return kn.value;
    return -1;
  };
  const std::string inTask = "its k and v copied in the task", vCopied = "v copied per head";
  HalideKernel llm = kernel(1, 448, 16, 2), vit = kernel(18, 256, 4, 2);
  EXPECT_EQ(knob(llm, "head_tasks"), 2);
  EXPECT_NE(llm.schedule.find(inTask), std::string::npos) << llm.schedule;
  EXPECT_NE(llm.schedule.find(vCopied), std::string::npos) << llm.schedule;
  EXPECT_EQ(knob(vit, "head_tasks"), 2);
  EXPECT_NE(vit.schedule.find(vCopied), std::string::npos) << vit.schedule;
  // 16 kv heads are 2 tasks per thread on 8 threads, not on 16.
  EXPECT_EQ(knob(kernel(1, 448, 16, 8), "head_tasks"), 2);
  HalideKernel llm16 = kernel(1, 448, 16, 16);
  EXPECT_EQ(knob(llm16, "head_tasks"), 1);
  EXPECT_NE(llm16.schedule.find(vCopied), std::string::npos) << llm16.schedule;
  EXPECT_EQ(knob(kernel(1, 192, 16, 16), "head_tasks"), 1);  // 1.5 MiB
  EXPECT_EQ(knob(kernel(1, 96, 16, 16), "head_tasks"), 0);   // 768 KiB
  HalideKernel vit64 = kernel(18, 256, 4, 64);               // 72 tasks for 64 threads
  EXPECT_EQ(knob(vit64, "head_tasks"), 0);
  EXPECT_EQ(vit64.schedule.find("copied"), std::string::npos) << vit64.schedule;
  // 15 heads of 64: rows 3840 bytes apart spread over 16 L1 sets, nothing to copy.
  HalideKernel spread = kernel(1, 448, 15, 2);
  EXPECT_EQ(knob(spread, "head_tasks"), 1);
  EXPECT_EQ(spread.schedule.find("copied"), std::string::npos) << spread.schedule;
  EXPECT_EQ(knob(kernel(96, 3, 4, 2), "head_tasks"), -1);  // one tile per batch: nothing to order
}

Tensor run(HalideKernel &k, OneOp &, std::vector<In> &ins, const Tensor &ref, const Halide::Target &t);

// Runs the kernel of `kind` with `knobs` set through a schedule database (as
// one of etac tune's would) against the evaluator; its schedule must say
// `says`.
void checkForcedKnobs(const std::string &kind, std::vector<In> ins, const Attrs &attrs,
                      const std::map<std::string, int> &knobs, const std::string &says) {
  std::unique_ptr<OneOp> o = build(kind, ins, attrs);
  Tensor ref = evaluateOp(*o->op, o->args).at(0);
  KernelOptions opts;
  opts.target = Halide::get_jit_target_from_environment();
  std::optional<HalideKernel> def = codegen::makeKernel(*o->op, opts);
  ASSERT_TRUE(def);
  codegen::ScheduleDatabase db;
  db.path = "test.json";
  for (const auto &[name, value] : knobs) db.kernels[def->scheduleKey].knobs[name] = value;
  opts.schedules = &db;
  std::optional<HalideKernel> k = codegen::makeKernel(*o->op, opts);
  ASSERT_TRUE(k && k->tuned);
  EXPECT_NE(k->schedule.find(says), std::string::npos) << k->schedule;
  Tensor got = run(*k, *o, ins, ref, opts.target);
  EXPECT_LE(relativeError(got, ref), 1e-5) << k->key << " " << k->schedule;
  std::printf("  %-9s %-28s matches  [%s]\n", kind.c_str(), o->op->output()->type.str().c_str(),
              k->schedule.c_str());
}

// One task per (batch, kv head) forced (head_tasks = 2), against the
// evaluator: RoPE (q rotated once per head), grouped-query heads, a mask,
// dynamic lengths, a partial last tile, packed q/k/v, several batches.
TEST(CodegenKernels, AttentionPerHeadTasks) {
  auto forced = [](std::vector<In> ins, const Attrs &attrs) {
    checkForcedKnobs("Attention", ins, attrs, {{"head_tasks", 2}}, "parallel over (batch, kv head)");
  };
  auto ropeInputs = [](int64_t l, int64_t dk, bool dynamic) {
    Ints pos(l);
    for (int64_t i = 0; i < l; ++i) pos[i] = 3 * i + 1;
    std::vector<float> f(dk / 2);
    for (int64_t i = 0; i < dk / 2; ++i) f[i] = std::pow(10000.f, -2.f * i / dk);
    Tensor p = i64s(pos);
    return std::vector<In>{input(dynamic ? i64({Dim::symbol("n")}) : p.type(), p), input(f32s({dk / 2}, f))};
  };
  for (bool interleaved : {false, true}) {
    // 4 query heads over 2 kv heads of 16, causal, RoPE, 37 rows (dynamic).
    Tensor q = randn({1, 37, 64}, 1), k = randn({1, 37, 32}, 2), v = randn({1, 37, 32}, 3);
    std::vector<In> ins = {input(dyn(q.shape(), 1), q), input(dyn(k.shape(), 1), k),
                           input(dyn(v.shape(), 1), v), absent()};
    for (In &in : ropeInputs(37, 16, true)) ins.push_back(in);
    forced(ins, {{"heads", int64_t(4)},
                 {"kv_heads", int64_t(2)},
                 {"scale", 0.25},
                 {"causal", int64_t(1)},
                 {"interleaved", int64_t(interleaved)}});
  }
  {
    // Two batches, an additive mask [B, 1, Lq, Lk], 3 heads of 8 (dv 12),
    // and one batch with a mask [1, 1, Lq, Lk]; 21 rows: a full tile and a
    // partial one.
    Tensor q = randn({2, 21, 24}, 4), k = randn({2, 21, 24}, 5), v = randn({2, 21, 36}, 6),
           m = randn({2, 1, 21, 21}, 7), m1 = randn({1, 1, 21, 21}, 8);
    forced({input(q), input(k), input(v), input(m)}, {{"heads", int64_t(3)}, {"scale", 0.35}});
    forced({input(randn({1, 21, 24}, 9)), input(randn({1, 21, 24}, 10)), input(randn({1, 21, 24}, 11)),
            input(m1)},
           {{"heads", int64_t(3)}, {"scale", 0.35}});
  }
  {
    // Packed q/k/v of 16 heads of 64 (rows 12 KiB apart), causal, RoPE.
    Tensor qkv = randn({1, 40, 3072}, 8);
    std::vector<In> ins = {input(dyn(qkv.shape(), 1), qkv), absent(), absent(), absent()};
    for (In &in : ropeInputs(40, 64, true)) ins.push_back(in);
    forced(ins, {{"heads", int64_t(16)},
                 {"scale", 0.125},
                 {"causal", int64_t(1)},
                 {"packed", Ints{1024, 1024, 1024}}});
  }
}

void checkAttention(int64_t b, int64_t lq, int64_t lk, int64_t heads, int64_t dk, int64_t dv, bool causal,
                    bool rope, bool dynamic, bool cross = false, std::optional<Ints> maskShape = {},
                    const char *jit = nullptr, int64_t kvHeads = 0, bool interleaved = false) {
  int64_t kv = kvHeads ? kvHeads : heads;
  Tensor q = randn({b, lq, heads * dk}, 1), k = randn({b, lk, kv * dk}, 2), v = randn({b, lk, kv * dv}, 3);
  auto ty = [&](const Tensor &t) { return dynamic ? dyn(t.shape(), 1, "n") : t.type(); };
  std::vector<In> ins = {input(ty(q), q), input(ty(k), k), input(ty(v), v)};
  if (maskShape) {
    Tensor m = randn(*maskShape, 4);
    ins.push_back(input(m));
  } else if (rope) {
    ins.push_back(absent());
  }
  if (rope) {
    Ints pos(lq);
    for (int64_t i = 0; i < lq; ++i) pos[i] = 3 * i + 1;  // not the row index, as after ILSA
    Tensor p = i64s(pos);
    ins.push_back(input(dynamic ? i64({Dim::symbol("n")}) : p.type(), p));
    std::vector<float> f(dk / 2);
    for (int64_t i = 0; i < dk / 2; ++i) f[i] = std::pow(10000.f, -2.f * i / dk);
    ins.push_back(input(f32s({dk / 2}, f)));
  }
  Attrs attrs{{"heads", heads}, {"scale", 1.0 / std::sqrt(double(dk))}, {"causal", int64_t(causal)}};
  if (kvHeads) attrs["kv_heads"] = kvHeads;
  if (interleaved) attrs["interleaved"] = int64_t{1};
  check(std::string("Attention"), ins, attrs, cross, jit);
}

// q, k, v packed in one operand (pack-qkv), against the evaluator (which
// copies the blocks apart): the kernel reads them at column offsets.
void checkPackedAttention(int64_t b, int64_t l, int64_t heads, int64_t kvHeads, int64_t dk, int64_t dv,
                          bool causal, bool rope) {
  int64_t wq = heads * dk, wk = kvHeads * dk, wv = kvHeads * dv;
  Tensor qkv = randn({b, l, wq + wk + wv}, 5);
  std::vector<In> ins = {input(dyn(qkv.shape(), 1), qkv), absent(), absent()};
  if (rope) {
    ins.push_back(absent());
    Ints pos(l);
    for (int64_t i = 0; i < l; ++i) pos[i] = 2 * i + 3;
    ins.push_back(input(i64({Dim::symbol("n")}), i64s(pos)));
    std::vector<float> f(dk / 2);
    for (int64_t i = 0; i < dk / 2; ++i) f[i] = std::pow(10000.f, -2.f * i / dk);
    ins.push_back(input(f32s({dk / 2}, f)));
  }
  Attrs attrs{{"heads", heads},
              {"kv_heads", kvHeads},
              {"scale", 1.0 / std::sqrt(double(dk))},
              {"causal", int64_t(causal)},
              {"packed", Ints{wq, wk, wv}}};
  check(std::string("Attention"), ins, attrs);
}

TEST(CodegenKernels, PackedAttention) {
  checkPackedAttention(1, 37, 16, 16, 64, 64, true, true);  // LLM: rows 12 KiB apart, k and v copied
  checkPackedAttention(3, 20, 4, 4, 16, 16, false, false);  // ViT, read in place
  checkPackedAttention(1, 19, 4, 2, 8, 12, true, true);     // GQA, dv != dk
}

TEST(CodegenKernels, AttentionGroupedQueryAndInterleavedRope) {
  checkAttention(1, 9, 9, 4, 8, 8, true, true, true, false, {}, nullptr, 2, false);  // GQA, rotate-half
  checkAttention(1, 9, 9, 4, 8, 8, true, true, true, false, {}, nullptr, 0, true);   // GPT-J pairs
  checkAttention(2, 6, 6, 6, 8, 4, false, false, false, false, {}, nullptr, 3, false);
  checkAttention(1, 7, 7, 4, 16, 16, true, true, false, false, {}, nullptr, 1, true);  // one kv head
}

TEST(CodegenKernels, Attention) {
  checkAttention(3, 16, 16, 4, 16, 16, false, false, false);  // ViT
  checkAttention(96, 3, 3, 4, 16, 16, false, false, false);   // temporal
  checkAttention(1, 8, 13, 4, 16, 16, false, false, true);    // decoder cross-attention, dynamic keys
  checkAttention(1, 5, 7, 2, 8, 8, false, false, false, false, Ints{5, 7});  // additive mask
  checkAttention(1, 6, 6, 2, 8, 8, false, false, false, false, Ints{1, 2, 1, 6});
  for (int64_t l : {5, 17, 120}) checkAttention(1, l, l, 4, 32, 32, true, true, true, l == 17);  // LLM
  checkAttention(1, 9, 9, 3, 8, 10, true, false, false);  // odd head sizes, causal without RoPE
  checkAttention(1, 19, 19, 4, 32, 32, true, true, true, false, {}, kAvx2);
  // 16 heads of 64: k and v rows 4 KiB apart, both copied per head; at 160
  // keys one batch's k and v (1.3 MB) exceed half the assumed L2, so one
  // task per (tile, head).
  checkAttention(1, 37, 37, 16, 64, 64, true, true, true);
  checkAttention(1, 160, 160, 16, 64, 64, false, false, false);
}

// An additive mask over a sequence of a full query tile and a partial one,
// in the default schedule (one task per tile), of every rank the mask
// broadcasts from. Halide 14 gave NaN for the full tiles when the kernel
// read the mask in place inside the softmax (see mask_tile).
TEST(CodegenKernels, AttentionMasksWithAPartialTile) {
  for (int64_t l : {21, 34}) {
    Tensor q = randn({1, l, 24}, 1), k = randn({1, l, 24}, 2), v = randn({1, l, 24}, 3);
    for (const Ints &mask : {Ints{l, l}, Ints{3, l, l}, Ints{1, 1, l, l}, Ints{1, 3, l, l}})
      check("Attention", {input(q), input(k), input(v), input(randn(mask, 4))},
            {{"heads", int64_t(3)}, {"scale", 0.35}});
  }
  // With causal and RoPE as well (a padding mask over an LLM's sequence), 16
  // heads of 64 (per-head tasks, k and v copied).
  checkAttention(1, 21, 21, 3, 8, 8, true, true, false, false, Ints{1, 1, 21, 21});
  checkAttention(1, 37, 37, 16, 64, 64, true, true, false, false, Ints{1, 1, 37, 37});
}

TEST(CodegenKernels, Norms) {
  check("RMSNorm", {input(dyn({1, 17, 128}, 1), randn({1, 17, 128}, 1)), input(randn({128}, 2))},
        {{"epsilon", 1e-6}}, true);
  check("RMSNorm", {input(randn({3, 5, 33}, 3)), input(randn({33}, 4))}, {{"epsilon", 1e-6}});
  check("LayerNormalization", {input(randn({18, 16, 64}, 5)), input(randn({64}, 6)), input(randn({64}, 7))},
        {{"axis", int64_t(-1)}, {"epsilon", 1e-5}}, true);
  check("LayerNormalization", {input(randn({7, 13}, 8)), input(randn({13}, 9))}, {{"axis", int64_t(-1)}});
}

// A constant scale of ones (what fold-norm-scale leaves) is not multiplied
// by, and the kernel's key says so; a constant scale of other values is.
TEST(CodegenKernels, NormsSkipAUnitScale) {
  Tensor ones = Tensor::fromVector(DType::F32, {64}, std::vector<float>(64, 1.f));
  Tensor x = randn({3, 16, 64}, 1);
  auto kernel = [](const std::string &kind, std::vector<In> ins) {
    std::unique_ptr<OneOp> o = build(kind, ins, {{"epsilon", 1e-5}});
    KernelOptions opts;
    opts.target = Halide::get_jit_target_from_environment();
    std::optional<HalideKernel> k = codegen::makeKernel(*o->op, opts);
    EXPECT_TRUE(k);
    return k ? *k : HalideKernel();
  };
  const std::string skipped = "its scale of ones not multiplied by";
  for (const char *kind : {"RMSNorm", "LayerNormalization"}) {
    HalideKernel unit = kernel(kind, {input(x), constant(ones)});
    HalideKernel scaled = kernel(kind, {input(x), constant(randn({64}, 2))});
    EXPECT_NE(unit.schedule.find(skipped), std::string::npos) << unit.schedule;
    EXPECT_EQ(scaled.schedule.find(skipped), std::string::npos) << scaled.schedule;
    EXPECT_NE(unit.key, scaled.key);
    check(kind, {input(x), constant(ones)}, {{"epsilon", 1e-5}});
    check(kind, {input(x), constant(randn({64}, 2))}, {{"epsilon", 1e-5}});
  }
}

TEST(CodegenKernels, Elementwise) {
  check("GELU", {input(randn({5, 37}, 1))}, {{"approximate", std::string("none")}}, true);
  check("GELU", {input(randn({1, 96, 128}, 2))}, {{"approximate", std::string("tanh")}});
  check("SiLU", {input(dyn({1, 17, 40}, 1), randn({1, 17, 40}, 3))});
  check("Add", {input(randn({18, 16, 64}, 4)), input(randn({16, 64}, 5))}, {}, true);
  check("Mul", {input(randn({96, 3, 64}, 6)), input(randn({3, 1}, 7))});
  check("Div", {input(randn({96, 64}, 8)), input(randn({96, 1}, 9))});
  check("Sub", {input(randn({5, 3}, 10)), input(scalar(0.5))});
  Tensor a = randn({1, 17, 128}, 11), b = randn({1, 17, 128}, 12);
  check("Add", {input(dyn(a.shape(), 1), a), input(dyn(b.shape(), 1), b)});
}

TEST(CodegenKernels, Reductions) {
  check("ReduceSum", {input(randn({96, 3, 64}, 1)), constant(i64s({1}))}, {{"keepdims", int64_t(0)}}, true);
  check("ReduceMean", {input(randn({5, 33}, 2))}, {{"axes", Ints{-1}}, {"keepdims", int64_t(1)}});
  check("ReduceSum", {input(randn({4, 7}, 3))}, {{"keepdims", int64_t(0)}});
  check("ReduceMean", {input(dyn({1, 17, 8}, 1), randn({1, 17, 8}, 4))}, {{"axes", Ints{1}}});
}

TEST(CodegenKernels, RotaryEmbedding) {
  for (int64_t interleaved : {0, 1}) {
    check("RotaryEmbedding",
          {input(randn({1, 2, 5, 8}, 1)), input(i64s({0, 1, 2, 3, 7})),
           input(f32s({4}, {1, 0.3f, 0.01f, 1e-3f}))},
          {{"interleaved", interleaved}}, interleaved == 0);
    Tensor x = randn({1, 6, 16}, 2);
    check("RotaryEmbedding",
          {input(dyn(x.shape(), 1), x),
           input(TensorType(DType::I64, {Dim::symbol("n")}), i64s({5, 4, 3, 2, 1, 0})),
           input(f32s({1, 8}, {1, 0.5f, 0.25f, 0.1f, 0.05f, 0.01f, 0.005f, 1e-3f}))},
          {{"interleaved", interleaved}});
  }
}

TEST(CodegenKernels, Conv) {
  check("Conv", {input(randn({2, 3, 16, 16}, 1)), input(randn({8, 3, 8, 8}, 2)), input(randn({8}, 3))},
        {{"kernel_shape", Ints{8, 8}}, {"strides", Ints{8, 8}}, {"pads", Ints{0, 0, 0, 0}}}, true);
  check("Conv", {input(randn({1, 2, 7, 7}, 4)), input(randn({5, 2, 3, 3}, 5))}, {{"pads", Ints{1, 1, 1, 1}}});
  // Patch embeddings with constant filters: the matrix product (a partial
  // register block of 40 filters; 30 x 30 leaves a 2-pixel remainder).
  check("Conv",
        {input(randn({2, 3, 28, 28}, 20)), constant(randn({40, 3, 14, 14}, 21)), constant(randn({40}, 22))},
        {{"kernel_shape", Ints{14, 14}}, {"strides", Ints{14, 14}}});
  check("Conv", {input(randn({3, 2, 30, 30}, 23)), constant(randn({64, 2, 7, 7}, 24))},
        {{"kernel_shape", Ints{7, 7}}, {"strides", Ints{7, 7}}}, false, kAvx2);
  // The general kernel: 1-D, 3-D, grouped and depthwise.
  check("Conv", {input(randn({2, 3, 11}, 6)), input(randn({4, 3, 3}, 7)), input(randn({4}, 8))},
        {{"strides", Ints{2}}, {"pads", Ints{1, 2}}, {"dilations", Ints{2}}}, true);
  check("Conv", {input(randn({1, 2, 5, 6, 7}, 9)), input(randn({3, 2, 2, 3, 2}, 10))},
        {{"auto_pad", std::string("SAME_UPPER")}, {"strides", Ints{1, 2, 2}}});
  check("Conv", {input(randn({2, 4, 7, 8}, 11)), input(randn({6, 2, 3, 3}, 12)), input(randn({6}, 13))},
        {{"group", int64_t(2)}, {"pads", Ints{1, 0, 1, 2}}});
  check("Conv", {input(randn({1, 8, 9, 9}, 14)), input(randn({8, 1, 3, 3}, 15))},
        {{"group", int64_t(8)}, {"auto_pad", std::string("SAME_LOWER")}, {"strides", Ints{2, 2}}});
}

TEST(CodegenKernels, DataMovement) {
  check("Transpose", {input(randn({2, 3, 4, 5}, 1))}, {{"perm", Ints{0, 2, 1, 3}}}, true);
  check("Transpose", {input(randn({18, 64, 16}, 2))}, {{"perm", Ints{0, 2, 1}}});
  Tensor mid = randn({1, 17, 8}, 4);
  check("Concat", {input(randn({1, 4, 8}, 3)), input(dyn(mid.shape(), 1), mid), input(randn({1, 3, 8}, 5))},
        {{"axis", int64_t(1)}}, true);
  check("Concat", {input(randn({5, 3}, 6)), input(randn({5, 9}, 7))}, {{"axis", int64_t(-1)}});
  Tensor x = randn({1, 20, 16}, 8);
  check("Slice",
        {input(dyn(x.shape(), 1), x), constant(i64s({16})), constant(i64s({INT64_MAX})), constant(i64s({1}))},
        {}, true);
  check("Slice", {input(x), constant(i64s({-7, 1})), constant(i64s({-1, 16})), constant(i64s({1, 2})),
                  constant(i64s({2, 3}))});
  check("Slice",
        {input(x), constant(i64s({-1})), constant(i64s({-30})), constant(i64s({1})), constant(i64s({-3}))});
}

TEST(CodegenKernels, Gather) {
  Tensor ids = ints({1, 9}, {0, 5, 255, 3, -1, 7, 7, 100, 2});
  check("Gather", {input(randn({256, 128}, 1)), input(TensorType(DType::I64, {1, Dim::symbol("n")}), ids)},
        {}, true);
  Tensor h = randn({1, 17, 16}, 2);
  check("Gather", {input(dyn(h.shape(), 1), h), input(i64s({0, 2, 3, 9, 16}))}, {{"axis", int64_t(1)}});
  check("Positions", {input(dyn({1, 17, 8}, 1), randn({1, 17, 8}, 3))}, {{"axis", int64_t(1)}}, true);
}

// Runs `k` on the operand values into a fresh tensor shaped like `ref`,
// packed operands packed as the compiler stores them.
Tensor run(HalideKernel &k, OneOp &, std::vector<In> &ins, const Tensor &ref, const Halide::Target &t) {
  size_t p = 0;
  std::vector<Tensor> packed;
  packed.reserve(ins.size());
  for (size_t i = 0; i < ins.size(); ++i) {
    if (ins[i].absent) continue;
    Tensor *v = &ins[i].value;
    for (const codegen::PackedOperand &pk : k.packed)
      if (pk.operand == i) packed.push_back(pk.pack(*v)), v = &packed.back();
    k.params.at(p++).set(view(*v));
  }
  Tensor out(ref.dtype(), ref.shape());
  std::vector<Halide::Buffer<>> obs = {view(out)};
  Halide::Realization rz(obs);
  k.pipeline.realize(rz, t);
  return out;
}

// Knobs change schedules, never results: the kernel with every knob at its
// smallest candidate, then every knob at its largest (the extremes are where
// tails and unrolling differ most; two settings keep the JIT time down),
// against the evaluator and the default schedule's output.
void checkKnobs(const std::string &kind, std::vector<In> ins, Attrs attrs = {}) {
  std::unique_ptr<OneOp> o = build(kind, ins, attrs);
  Tensor ref = evaluateOp(*o->op, o->args).at(0);
  KernelOptions opts;
  opts.target = Halide::get_jit_target_from_environment();
  std::optional<HalideKernel> def = codegen::makeKernel(*o->op, opts);
  ASSERT_TRUE(def);
  ASSERT_FALSE(def->knobs.empty()) << def->key << " has no knobs";
  Tensor base = run(*def, *o, ins, ref, opts.target);
  for (bool largest : {false, true}) {
    codegen::ScheduleDatabase db;
    db.path = "test.json";
    std::string setting;
    for (const codegen::Knob &knob : def->knobs) {
      int c = largest ? knob.candidates.back() : knob.candidates.front();
      db.kernels[def->scheduleKey].knobs[knob.name] = c;
      setting += " " + knob.name + "=" + std::to_string(c);
    }
    KernelOptions ko = opts;
    ko.schedules = &db;
    std::optional<HalideKernel> k = codegen::makeKernel(*o->op, ko);
    ASSERT_TRUE(k && k->tuned);
    Tensor got = run(*k, *o, ins, ref, opts.target);
    EXPECT_LE(relativeError(got, ref), 1e-5) << def->key << setting;
    EXPECT_LE(relativeError(got, base), 1e-6) << def->key << setting;
    std::printf("  %-10s %-16s matches with%s\n", kind.c_str(), o->op->output()->type.str().c_str(),
                setting.c_str());
  }
}

TEST(CodegenKnobs, ExtremeCandidatesGiveTheSameResults) {
  checkKnobs("Linear", {input(dyn({1, 17, 64}, 1), randn({1, 17, 64}, 6)), input(randn({64, 40}, 7)),
                        input(randn({40}, 8))});
  // Packed weights (the layout follows nr) swept in panels (panel_kib).
  checkKnobs("Linear", {input(dyn({1, 17, 512}, 1), randn({1, 17, 512}, 6)), constant(randn({512, 136}, 7)),
                        constant(randn({136}, 8))});
  checkKnobs("SwiGLU", {input(randn({1, 9, 64}, 1)), constant(randn({64, 104}, 2)),
                        constant(randn({64, 104}, 3)), constant(randn({104, 40}, 4))});
  checkKnobs("SwiGLU", {input(dyn({1, 17, 32}, 1), randn({1, 17, 32}, 1)), input(randn({32, 48}, 2)),
                        input(randn({32, 48}, 3)), input(randn({48, 24}, 4))});
  Tensor q = randn({1, 17, 64}, 1), k = randn({1, 17, 64}, 2), v = randn({1, 17, 64}, 3);
  checkKnobs("Attention",
             {input(dyn(q.shape(), 1), q), input(dyn(k.shape(), 1), k), input(dyn(v.shape(), 1), v)},
             {{"heads", int64_t(2)}, {"scale", 0.17}, {"causal", int64_t(1)}});
  checkKnobs("GELU", {input(randn({3, 17, 40}, 2))}, {{"approximate", std::string("none")}});
  checkKnobs("RMSNorm", {input(randn({3, 5, 33}, 3)), input(randn({33}, 4))}, {{"epsilon", 1e-6}});
}

// Where every thread gets at least 4 column panels, each panel is one
// parallel task with its row tiles inside it (Tiles::panelTasks): on 2
// threads by default bench's
// LLM q/k/v (448 x 1024 x 3072, 16 panels of 192 columns on AVX-512) and
// SwiGLU's two products, not its o_proj (1024 x 1024: 4 panels). Forced on
// with small panels, the results match the evaluator: rows that mr does not
// divide, dynamic rows (fewer than mr too), rows over several images.
TEST(CodegenKnobs, PanelsRunAsParallelTasks) {
  auto schedule = [](const std::string &kind, std::vector<In> ins, int threads = 2) {
    std::unique_ptr<OneOp> o = build(kind, ins, {});
    KernelOptions opts;
    opts.target = Halide::Target("x86-64-linux-avx512_skylake");
    opts.parallelism = threads;
    std::optional<HalideKernel> k = codegen::makeKernel(*o->op, opts);
    EXPECT_TRUE(k);
    return k ? k->schedule : std::string();
  };
  const std::string tasks = "panels parallel (all row tiles of a panel in one task)";
  // At least 4 panels per thread: 16 panels are enough for 4 threads, not 8.
  EXPECT_NE(
      schedule("Linear", {input(randn({1, 448, 1024}, 1)), constant(randn({1024, 3072}, 2))}, 4).find(tasks),
      std::string::npos);
  EXPECT_EQ(
      schedule("Linear", {input(randn({1, 448, 1024}, 1)), constant(randn({1024, 3072}, 2))}, 8).find(tasks),
      std::string::npos);
  EXPECT_NE(
      schedule("Linear", {input(randn({1, 448, 1024}, 1)), constant(randn({1024, 3072}, 2))}).find(tasks),
      std::string::npos);
  EXPECT_EQ(
      schedule("Linear", {input(randn({1, 448, 1024}, 1)), constant(randn({1024, 1024}, 2))}).find(tasks),
      std::string::npos);
  std::string swiglu =
      schedule("SwiGLU", {input(randn({1, 122, 1024}, 1)), constant(randn({1024, 2816}, 2)),
                          constant(randn({1024, 2816}, 3)), constant(randn({2816, 1024}, 4))});
  EXPECT_NE(swiglu.find("48x8, L2 panels of 48 columns, panels parallel"), std::string::npos) << swiglu;
  EXPECT_NE(swiglu.find(tasks), std::string::npos) << swiglu;

  auto forced = [](const std::string &kind, std::vector<In> ins, const std::map<std::string, int> &knobs) {
    checkForcedKnobs(kind, ins, {}, knobs, "panels parallel");
  };
  const std::map<std::string, int> linear = {{"panel_kib", 256}, {"panel_tasks", 1}};
  // 400 columns: a guarded column tail in the last panel.
  for (const Ints &shape :
       {Ints{1, 29, 256}, Ints{1, 17, 256}, Ints{1, 5, 256}, Ints{3, 7, 256}, Ints{2, 29, 256}}) {
    Tensor x = randn(shape, 3);
    for (bool dynamic : {false, true})
      forced("Linear",
             {input(dynamic ? dyn(shape, 1) : x.type(), x), constant(randn({256, 400}, 4)),
              constant(randn({400}, 5))},
             linear);
  }
  const std::map<std::string, int> both = {
      {"h_panel_kib", 256}, {"h_panel_tasks", 1}, {"panel_kib", 256}, {"panel_tasks", 1}};
  for (int64_t rows : {21, 5})
    forced("SwiGLU",
           {input(dyn({1, rows, 128}, 1), randn({1, rows, 128}, 6)), constant(randn({128, 272}, 7)),
            constant(randn({128, 272}, 8)), constant(randn({272, 352}, 9))},
           both);
  forced("SwiGLU",
         {input(randn({2, 13, 128}, 10)), constant(randn({128, 272}, 11)), constant(randn({128, 272}, 12)),
          constant(randn({272, 352}, 13))},
         both);
}

// A database value outside a knob's candidates, or a knob the kernel does not
// have, is an error naming the file.
TEST(CodegenKnobs, BadDatabaseEntriesAreErrors) {
  std::vector<In> ins = {input(randn({7, 33}, 1)), input(randn({33, 16}, 2))};
  std::unique_ptr<OneOp> o = build("Linear", ins, {});
  KernelOptions opts;
  std::optional<HalideKernel> def = codegen::makeKernel(*o->op, opts);
  ASSERT_TRUE(def);
  codegen::ScheduleDatabase db;
  db.path = "bad.json";
  db.kernels[def->scheduleKey].knobs["mr"] = 5;
  opts.schedules = &db;
  try {
    codegen::makeKernel(*o->op, opts);
    FAIL() << "mr=5 accepted";
  } catch (const Error &e) {
    EXPECT_NE(std::string(e.what()).find("bad.json: kernel 'Linear("), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("knob 'mr' = 5 is not one of its values"), std::string::npos)
        << e.what();
  }
  db.kernels[def->scheduleKey].knobs = {{"tile", 4}};
  try {
    codegen::makeKernel(*o->op, opts);
    FAIL() << "unknown knob accepted";
  } catch (const Error &e) {
    EXPECT_NE(std::string(e.what()).find("has no knob 'tile'"), std::string::npos) << e.what();
  }
}

// Halide 14's autoscheduler plugins schedule the unscheduled pipelines
// (the estimates come from the op's types); the results stay right.
TEST(CodegenKnobs, Autoschedulers) {
  std::vector<In> ins = {input(dyn({1, 17, 64}, 1), randn({1, 17, 64}, 6)), input(randn({64, 40}, 7))};
  std::unique_ptr<OneOp> o = build("Linear", ins, {});
  Tensor ref = evaluateOp(*o->op, o->args).at(0);
  for (const char *a : {"adams2019", "mullapudi2016", "li2018"}) {
    KernelOptions opts;
    opts.target = Halide::get_jit_target_from_environment();
    opts.autoscheduler = a;
    opts.estimateDims = {{"n", 17}};
    std::optional<HalideKernel> k = codegen::makeKernel(*o->op, opts);
    ASSERT_TRUE(k);
    EXPECT_EQ(k->autoscheduler, a) << "fell back to the default schedule";
    Tensor got = run(*k, *o, ins, ref, opts.target);
    EXPECT_LE(relativeError(got, ref), 1e-5) << a;
  }
}

TEST(CodegenKernels, NoKernelForViews) {
  std::unique_ptr<OneOp> o = build("Reshape", {input(randn({2, 6}, 1)), constant(i64s({3, 4}))}, {});
  EXPECT_FALSE(codegen::makeKernel(*o->op, {}));
  EXPECT_TRUE(codegen::isView(*o->op));
}

}  // namespace
}  // namespace etac::test
