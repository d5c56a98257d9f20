// The generated code's ILSA (runtime/src/Ilsa.cpp) against the reference
// evaluator's ILSA kernels (ir/eval/kernels/Ilsa.cpp): two independent
// implementations of models/README.md's rules, on random data.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <thread>

#include "OpTestUtil.h"
#include "etac/runtime/Ilsa.h"
#include "etac/runtime/Parallel.h"

namespace etac {
namespace {

using namespace test;

// tiny's layout: 4 prefix tokens, then per camera 2 tags + 16 visual tokens.
std::vector<int64_t> tinySegments() {
  std::vector<int64_t> s;
  for (int64_t c = 0; c < 6; ++c) s.insert(s.end(), {6 + 18 * c, 16, c});
  return s;
}

std::vector<int64_t> iota(int64_t n) {
  std::vector<int64_t> r(n);
  for (int64_t i = 0; i < n; ++i) r[i] = i;
  return r;
}

rt::IlsaStrategy strategyOf(const std::string &s) {
  if (s == "topk-only") return rt::IlsaStrategy::TopkOnly;
  if (s == "random") return rt::IlsaStrategy::Random;
  if (s == "per-view") return rt::IlsaStrategy::PerView;
  if (s == "fastv") return rt::IlsaStrategy::FastV;
  return rt::IlsaStrategy::Ilsa;
}

TEST(RuntimeIlsa, MatchesTheReferenceEvaluator) {
  const int64_t L = 120, D = 16, heads = 2, hd = 8;
  std::vector<int64_t> segs = tinySegments();
  rt::IlsaLayout layout{segs.data(), static_cast<int>(segs.size() / 3)};
  Tensor h = randn({1, L, D}, 1), q = randn({1, L, D}, 2), k = randn({1, L, D}, 3);
  Tensor pos = i64s(iota(L));
  Tensor invFreq = f32s({hd / 2}, {1.0f, 0.1f, 0.01f, 0.001f});
  std::vector<unsigned char> scratch(1 << 20);

  // Stage 0.
  Tensor anchorsRef = run("ILSAAnchors", {&h, &pos}, {{"visual_segments", segs}})[0];
  std::vector<char> anchors(L);
  rt::ilsaAnchors(h.data<float>(), L, D, pos.data<int64_t>(), layout, scratch.data(),
                  reinterpret_cast<bool *>(anchors.data()));
  for (int64_t i = 0; i < L; ++i) EXPECT_EQ(anchors[i] != 0, anchorsRef.data<bool>()[i]) << i;

  // Stage 1 and the fastv row.
  float scale = 1 / std::sqrt(float(hd));
  Tensor scoreRef = run("ILSAScore", {&q, &k, &anchorsRef}, {{"heads", heads}, {"scale", double(scale)}})[0];
  std::vector<float> score(L), probe(L);
  ASSERT_TRUE(rt::ilsaScore(q.data<float>(), k.data<float>(), anchorsRef.data<bool>(), L, heads, heads, hd,
                            scale, scratch.data(), score.data()));
  // Grouped k: q as 4 heads of 4, k with 2 kv heads (query head h reads kv
  // head h / 2), as the evaluator reads kv_heads.
  Tensor k2 = randn({1, L, 8}, 4);
  Tensor groupedRef = run("ILSAScore", {&q, &k2, &anchorsRef},
                          {{"heads", int64_t(4)}, {"kv_heads", int64_t(2)}, {"scale", 0.5}})[0];
  std::vector<float> grouped(L);
  ASSERT_TRUE(rt::ilsaScore(q.data<float>(), k2.data<float>(), anchorsRef.data<bool>(), L, 4, 2, 4, 0.5f,
                            scratch.data(), grouped.data()));
  for (int64_t i = 0; i < L; ++i) EXPECT_NEAR(grouped[i], groupedRef.data<float>()[i], 1e-6f) << i;
  Tensor probeRef = run("ILSAProbeScore", {&q, &k, &pos, &invFreq},
                        {{"heads", heads}, {"scale", double(scale)}, {"visual_segments", segs}})[0];
  ASSERT_TRUE(rt::ilsaProbeScore(q.data<float>(), k.data<float>(), pos.data<int64_t>(), invFreq.data<float>(),
                                 L, heads, hd, scale, layout, scratch.data(), probe.data()));
  for (int64_t i = 0; i < L; ++i) {
    EXPECT_NEAR(score[i], scoreRef.data<float>()[i], 1e-6f) << i;
    EXPECT_NEAR(probe[i], probeRef.data<float>()[i], 1e-6f) << i;
  }

  // Selection, every strategy, a few budgets.
  for (const std::string strategy : {"ilsa", "topk-only", "random", "per-view", "fastv"})
    for (double prune : {0.0, 0.35, 0.6, 0.85}) {
      const Tensor *s = strategy == "random" ? nullptr : strategy == "fastv" ? &probeRef : &scoreRef;
      Attrs attrs{{"visual_segments", segs}, {"visual", int64_t(96)}, {"prune", prune},
                  {"recycle", 0.2},          {"strategy", strategy},  {"seed", int64_t(5)}};
      Tensor want = run("ILSASelect", {s, &h, &pos}, attrs)[0];
      rt::IlsaSelectParams p{layout, 96, prune, 0.2, strategyOf(strategy), 5};
      ASSERT_LE(rt::ilsaSelectScratchBytes(L, D, p), scratch.size());
      ASSERT_EQ(rt::ilsaKeptLength(L, p), want.numel());
      std::vector<int64_t> kept(want.numel());
      char err[200];
      ASSERT_TRUE(rt::ilsaSelect(s ? s->data<float>() : nullptr, h.data<float>(), pos.data<int64_t>(), L, D,
                                 p, scratch.data(), kept.data(), err, sizeof err));
      EXPECT_EQ(kept, values<int64_t>(want)) << strategy << " prune=" << prune;
    }
}

// A parallelFor that runs every task on a thread of its own, started in
// reverse order and released together (each waits until all have started,
// so that tasks sharing memory would really overlap): the scoring steps must
// give the serial loop's numbers, and stay inside the scratch their
// *ScratchBytes functions size.
void threadPerTask(int tasks, rt::ParallelTask task, void *closure) {
  std::atomic<int> started{0};
  std::vector<std::thread> threads;
  for (int i = tasks - 1; i >= 0; --i)
    threads.emplace_back([&, i] {
      started.fetch_add(1);
      while (started.load() < tasks) std::this_thread::yield();
      task(closure, i);
    });
  for (std::thread &t : threads) t.join();
}

TEST(RuntimeIlsa, ParallelScoringMatchesSerialInItsScratch) {
  const int64_t L = 120, D = 16, heads = 2, kvHeads = 1, hd = 256;  // long tasks: a race overlaps
  std::vector<int64_t> segs = tinySegments();
  rt::IlsaLayout layout{segs.data(), static_cast<int>(segs.size() / 3)};
  Tensor h = randn({1, L, D}, 7), q = randn({1, L, heads * hd}, 8), k = randn({1, L, kvHeads * hd}, 9);
  std::vector<int64_t> pos = iota(L);
  constexpr size_t kGuard = 4096;
  struct Result {
    std::vector<char> anchors;
    std::vector<float> score;
  };
  auto score = [&]() {
    Result r{std::vector<char>(L), std::vector<float>(L)};
    size_t anchorBytes = rt::ilsaAnchorsScratchBytes(L), scoreBytes = rt::ilsaScoreScratchBytes(L, heads);
    std::vector<unsigned char> anchorScratch(anchorBytes + kGuard, 0xab),
        scoreScratch(scoreBytes + kGuard, 0xab);
    EXPECT_TRUE(rt::ilsaAnchors(h.data<float>(), L, D, pos.data(), layout, anchorScratch.data(),
                                reinterpret_cast<bool *>(r.anchors.data())));
    EXPECT_TRUE(rt::ilsaScore(q.data<float>(), k.data<float>(),
                              reinterpret_cast<const bool *>(r.anchors.data()), L, heads, kvHeads, hd, 0.5f,
                              scoreScratch.data(), r.score.data()));
    for (size_t i = anchorBytes; i < anchorScratch.size(); ++i)
      EXPECT_EQ(anchorScratch[i], 0xab) << "ilsaAnchors overran its scratch at " << i;
    for (size_t i = scoreBytes; i < scoreScratch.size(); ++i)
      EXPECT_EQ(scoreScratch[i], 0xab) << "ilsaScore overran its scratch at " << i;
    return r;
  };
  Result serial = score();
  rt::setParallelFor(threadPerTask);
  for (int round = 0; round < 20; ++round) {  // a race shows in some rounds only
    Result parallel = score();
    EXPECT_EQ(parallel.anchors, serial.anchors) << "round " << round;
    EXPECT_EQ(0, std::memcmp(parallel.score.data(), serial.score.data(), L * sizeof(float)))
        << "round " << round;
  }
  rt::setParallelFor(nullptr);

  // And both are the reference evaluator's.
  Tensor hT = h, posT = i64s(pos);
  Tensor anchorsRef = run("ILSAAnchors", {&hT, &posT}, {{"visual_segments", segs}})[0];
  for (int64_t i = 0; i < L; ++i) EXPECT_EQ(serial.anchors[i] != 0, anchorsRef.data<bool>()[i]) << i;
  Tensor scoreRef =
      run("ILSAScore", {&q, &k, &anchorsRef}, {{"heads", heads}, {"kv_heads", kvHeads}, {"scale", 0.5}})[0];
  for (int64_t i = 0; i < L; ++i) EXPECT_NEAR(serial.score[i], scoreRef.data<float>()[i], 1e-6f) << i;
}

TEST(RuntimeIlsa, RejectsPositionsWithAnotherVisualCount) {
  std::vector<int64_t> segs = tinySegments();
  rt::IlsaSelectParams p{{segs.data(), 6}, 63, 0.35, 0.1, rt::IlsaStrategy::Random, 0};
  std::vector<int64_t> pos = iota(120);
  std::vector<float> h(120 * 4, 1.0f);
  std::vector<unsigned char> scratch(rt::ilsaSelectScratchBytes(120, 4, p));
  std::vector<int64_t> kept(rt::ilsaKeptLength(120, p));
  char err[200] = "";
  EXPECT_FALSE(
      rt::ilsaSelect(nullptr, h.data(), pos.data(), 120, 4, p, scratch.data(), kept.data(), err, sizeof err));
  EXPECT_STREQ(err, "ILSA: the positions hold 96 visual tokens, the model was compiled for 63");
}

// End-relative segments (visual tokens after text of dynamic length): the
// runtime resolves [-34, 16, 0, -16, 16, 1] ([text T][view 0][2 tags][view 1])
// from L and `visual`, and must keep what the evaluator keeps for the static
// offsets [T, 16, 0, T + 18, 16, 1], at a first layer and at a second one on
// the survivors' original position ids.
TEST(RuntimeIlsa, EndRelativeSegmentsMatchStaticOffsets) {
  const int64_t T = 11, L = T + 34, D = 8, heads = 2, hd = 4;
  std::vector<int64_t> tail = {-34, 16, 0, -16, 16, 1}, fixed = {T, 16, 0, T + 18, 16, 1};
  Tensor h = randn({1, L, D}, 7), q = randn({1, L, D}, 8), k = randn({1, L, D}, 9), pos = i64s(iota(L));
  Tensor invFreq = f32s({hd / 2}, {1.0f, 0.01f});
  std::vector<unsigned char> scratch(1 << 20);
  float scale = 0.5f;
  char err[200] = "";
  std::vector<int64_t> positions = iota(L);
  Tensor hl = h;
  int64_t visual = 32;
  for (double prune : {0.35, 0.5}) {  // two ILSA layers
    int64_t n = static_cast<int64_t>(positions.size());
    Tensor p = i64s(positions);
    Tensor anchorsRef = run("ILSAAnchors", {&hl, &p}, {{"visual_segments", fixed}, {"visual", visual}})[0];
    rt::IlsaLayout layout{tail.data(), 2, visual};
    std::vector<char> anchors(n);
    ASSERT_TRUE(rt::ilsaAnchors(hl.data<float>(), n, D, positions.data(), layout, scratch.data(),
                                reinterpret_cast<bool *>(anchors.data())));
    for (int64_t i = 0; i < n; ++i) EXPECT_EQ(anchors[i] != 0, anchorsRef.data<bool>()[i]) << i;
    Tensor probeRef = run("ILSAProbeScore", {&q, &k, &pos, &invFreq},
                          {{"heads", heads}, {"scale", double(scale)}, {"visual_segments", fixed}})[0];
    std::vector<float> probe(L);
    rt::IlsaLayout full{tail.data(), 2};
    ASSERT_TRUE(rt::ilsaProbeScore(q.data<float>(), k.data<float>(), pos.data<int64_t>(),
                                   invFreq.data<float>(), L, heads, hd, scale, full, scratch.data(),
                                   probe.data()));
    for (int64_t i = 0; i < L; ++i) EXPECT_EQ(probe[i], probeRef.data<float>()[i]) << i;

    Tensor score = randn({n}, 100 + n);
    std::vector<int64_t> survivors;
    for (const std::string strategy : {"ilsa", "per-view", "fastv"}) {
      Attrs attrs{{"visual_segments", fixed},
                  {"visual", visual},
                  {"prune", prune},
                  {"recycle", 0.2},
                  {"strategy", strategy}};
      Tensor want = run("ILSASelect", {&score, &hl, &p}, attrs)[0];
      rt::IlsaSelectParams prm{{tail.data(), 2}, visual, prune, 0.2, strategyOf(strategy), 0};
      std::vector<int64_t> kept(rt::ilsaKeptLength(n, prm));
      ASSERT_TRUE(rt::ilsaSelect(score.data<float>(), hl.data<float>(), positions.data(), n, D, prm,
                                 scratch.data(), kept.data(), err, sizeof err))
          << err;
      ASSERT_EQ(kept, values<int64_t>(want)) << strategy << " prune=" << prune;
      if (strategy == "ilsa") survivors = kept;
    }
    std::vector<int64_t> next;  // the survivors' original ids, the next layer's input
    for (int64_t i : survivors) next.push_back(positions[i]);
    positions = next;
    visual = visual - static_cast<int64_t>(std::floor(prune * static_cast<double>(visual) + 1e-9));
    hl = randn({1, static_cast<int64_t>(positions.size()), D}, 50 + n);
  }
  EXPECT_EQ(static_cast<int64_t>(positions.size()), T + 2 + 11);  // text and tags, 32 -> 21 -> 11 visual
}

TEST(RuntimeIlsa, RejectsSegmentsOutsideTheSequence) {
  // [-34, 16) needs 34 positions; 20 positions of which all 32 "visual": L0 = 20.
  std::vector<int64_t> tail = {-34, 16, 0, -16, 16, 1};
  std::vector<int64_t> pos = iota(20);
  std::vector<float> h(20 * 4, 1.0f);
  std::vector<unsigned char> scratch(1 << 16);
  char err[200] = "";
  rt::IlsaLayout layout{tail.data(), 2};
  std::vector<char> anchors(20);
  EXPECT_FALSE(rt::ilsaAnchors(h.data(), 20, 4, pos.data(), layout, scratch.data(),
                               reinterpret_cast<bool *>(anchors.data())));
  rt::IlsaSelectParams p{layout, 32, 0.5, 0.0, rt::IlsaStrategy::Random, 0};
  std::vector<int64_t> kept(64);
  EXPECT_FALSE(
      rt::ilsaSelect(nullptr, h.data(), pos.data(), 20, 4, p, scratch.data(), kept.data(), err, sizeof err));
  EXPECT_STREQ(err,
               "ILSA: visual segment 0 (offset -34, length 16) lies outside the 20 positions of the original "
               "sequence or overlaps the one before");
}

}  // namespace
}  // namespace etac
