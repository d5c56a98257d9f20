// The generated code's ILSA (runtime/src/Ilsa.cpp) against the reference
// evaluator's ILSA kernels (ir/eval/kernels/Ilsa.cpp): two independent
// implementations of models/README.md's rules, on random data.
#include <gtest/gtest.h>

#include <cmath>

#include "OpTestUtil.h"
#include "etac/runtime/Ilsa.h"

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
  ASSERT_TRUE(rt::ilsaScore(q.data<float>(), k.data<float>(), anchorsRef.data<bool>(), L, heads, hd, scale,
                            scratch.data(), score.data()));
  Tensor probeRef = run("ILSAProbeScore", {&q, &k, &pos, &invFreq},
                        {{"heads", heads}, {"scale", double(scale)}, {"visual_segments", segs}})[0];
  ASSERT_TRUE(rt::ilsaProbeScore(q.data<float>(), k.data<float>(), pos.data<int64_t>(), invFreq.data<float>(), L,
                                 heads, hd, scale, layout, scratch.data(), probe.data()));
  for (int64_t i = 0; i < L; ++i) {
    EXPECT_NEAR(score[i], scoreRef.data<float>()[i], 1e-6f) << i;
    EXPECT_NEAR(probe[i], probeRef.data<float>()[i], 1e-6f) << i;
  }

  // Selection, every strategy, a few budgets.
  for (const std::string strategy : {"ilsa", "topk-only", "random", "per-view", "fastv"})
    for (double prune : {0.0, 0.35, 0.6, 0.85}) {
      const Tensor *s = strategy == "random" ? nullptr : strategy == "fastv" ? &probeRef : &scoreRef;
      Attrs attrs{{"visual_segments", segs}, {"visual", int64_t(96)}, {"prune", prune}, {"recycle", 0.2},
                  {"strategy", strategy},   {"seed", int64_t(5)}};
      Tensor want = run("ILSASelect", {s, &h, &pos}, attrs)[0];
      rt::IlsaSelectParams p{layout, 96, prune, 0.2, strategyOf(strategy), 5};
      ASSERT_LE(rt::ilsaSelectScratchBytes(L, D, p), scratch.size());
      ASSERT_EQ(rt::ilsaKeptLength(L, p), want.numel());
      std::vector<int64_t> kept(want.numel());
      char err[200];
      ASSERT_TRUE(rt::ilsaSelect(s ? s->data<float>() : nullptr, h.data<float>(), pos.data<int64_t>(), L, D, p,
                                 scratch.data(), kept.data(), err, sizeof err));
      EXPECT_EQ(kept, values<int64_t>(want)) << strategy << " prune=" << prune;
    }
}

TEST(RuntimeIlsa, RejectsPositionsWithAnotherVisualCount) {
  std::vector<int64_t> segs = tinySegments();
  rt::IlsaSelectParams p{{segs.data(), 6}, 63, 0.35, 0.1, rt::IlsaStrategy::Random, 0};
  std::vector<int64_t> pos = iota(120);
  std::vector<float> h(120 * 4, 1.0f);
  std::vector<unsigned char> scratch(rt::ilsaSelectScratchBytes(120, 4, p));
  std::vector<int64_t> kept(rt::ilsaKeptLength(120, p));
  char err[200] = "";
  EXPECT_FALSE(rt::ilsaSelect(nullptr, h.data(), pos.data(), 120, 4, p, scratch.data(), kept.data(), err, sizeof err));
  EXPECT_STREQ(err, "ILSA: the positions hold 96 visual tokens, the model was compiled for 63");
}

}  // namespace
}  // namespace etac
