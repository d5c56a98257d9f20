// ILSA: the budget rules, the --ilsa spec parser (every error case of
// models/eta_vla.py IlsaSpec.parse), the ops' type functions (symbolic L,
// strict operand checks) and small kernel cases by hand, including ties. The
// numerics against the PyTorch reference are in tests/lit/ilsa.
#include <gtest/gtest.h>

#include <cmath>

#include "OpTestUtil.h"
#include "etac/ir/Ilsa.h"
#include "etac/passes/IlsaSpec.h"

using namespace etac;
using namespace etac::test;

namespace {

// tiny's layout: 4 prefix + per view (2 tags, 16 visual), so view v's tokens
// start at 6 + 18 v.
Ints tinySegments() {
  Ints s;
  for (int64_t v = 0; v < 6; ++v) s.insert(s.end(), {6 + 18 * v, 16, v});
  return s;
}

std::string parseError(const std::string &spec) {
  try {
    parseIlsaSpec(spec);
  } catch (const Error &e) {
    return e.what();
  }
  return "(accepted)";
}

TEST(Ilsa, Budget) {
  IlsaBudget b = ilsaBudget(0.35, 0.1, 96);
  EXPECT_EQ(b.kept, 63);
  EXPECT_EQ(b.K, 57);
  EXPECT_EQ(b.kRec, 6);
  b = ilsaBudget(0.6, 0.1, 96);
  EXPECT_EQ(b.kept, 39);
  EXPECT_EQ(b.K, 36);
  EXPECT_EQ(b.kRec, 3);
  EXPECT_EQ(ilsaFloorFrac(0.29, 100), 29);  // the 1e-9 guard
  b = ilsaBudget(0.0, 0.1, 96);
  EXPECT_EQ(b.kept, 96);
  b = ilsaBudget(1.0, 0.5, 96);
  EXPECT_EQ(b.kept, 0);
  EXPECT_EQ(b.kRec, 0);
  EXPECT_EQ(ilsaSplitBudget(63, {16, 16, 16, 16, 16, 16}), (Ints{11, 11, 11, 10, 10, 10}));
  // Remainders 7*3 % 10 = 1, 7*5 % 10 = 5, 7*2 % 10 = 4: floors 2, 3, 1, leftover 1 to view 1.
  EXPECT_EQ(ilsaSplitBudget(7, {3, 5, 2}), (Ints{2, 4, 1}));
}

TEST(Ilsa, ParseSpec) {
  IlsaSpec s = parseIlsaSpec("layer=3,prune=0.35");
  EXPECT_EQ(s.layer, 3);
  EXPECT_DOUBLE_EQ(s.prune, 0.35);
  EXPECT_DOUBLE_EQ(s.recycle, 0.1);
  EXPECT_EQ(s.strategy, "ilsa");
  EXPECT_EQ(s.seed, 0);
  s = parseIlsaSpec(" prune= 0.6 , layer=+2,recycle=0,strategy=random,seed=-7 ");
  EXPECT_EQ(s.layer, 2);
  EXPECT_DOUBLE_EQ(s.prune, 0.6);
  EXPECT_DOUBLE_EQ(s.recycle, 0.0);
  EXPECT_EQ(s.strategy, "random");
  EXPECT_EQ(s.seed, -7);
  EXPECT_DOUBLE_EQ(parseIlsaSpec("layer=1,prune=1e-1,recycle=1").prune, 0.1);
  EXPECT_DOUBLE_EQ(parseIlsaSpec("layer=1,prune=.5").prune, 0.5);
  for (const char *st : {"ilsa", "topk-only", "random", "per-view", "fastv"})
    EXPECT_EQ(parseIlsaSpec(std::string("layer=1,prune=0.5,strategy=") + st).strategy, st);
}

TEST(Ilsa, ParseSpecErrors) {
  // Every message quotes the spec.
  EXPECT_TRUE(mentions(parseError("layer=3,prune"), "malformed --ilsa item 'prune' in 'layer=3,prune'"));
  EXPECT_TRUE(mentions(parseError(""), "malformed --ilsa item"));
  EXPECT_TRUE(mentions(parseError("layer=3,,prune=0.5"), "malformed --ilsa item ''"));
  EXPECT_TRUE(mentions(parseError("layer=,prune=0.5"), "malformed --ilsa item 'layer='"));
  EXPECT_TRUE(mentions(parseError("layer=1,prune=0.5,layer=2"), "duplicate key 'layer'"));
  EXPECT_TRUE(mentions(parseError("layer=1,prune=0.5,foo=1,bar=2"), "unknown --ilsa key(s) 'bar', 'foo'"));
  EXPECT_TRUE(mentions(parseError("layer =1,prune=0.5"), "unknown --ilsa key(s) 'layer '"));
  EXPECT_TRUE(mentions(parseError("prune=0.5"), "--ilsa needs layer= and prune=: 'prune=0.5'"));
  EXPECT_TRUE(mentions(parseError("layer=2"), "needs layer= and prune="));
  EXPECT_TRUE(
      mentions(parseError("layer=2.5,prune=0.5"), "bad number in --ilsa 'layer=2.5,prune=0.5': layer="));
  EXPECT_TRUE(mentions(parseError("layer=2,prune=half"), "bad number"));
  EXPECT_TRUE(mentions(parseError("layer=2,prune=0.5,recycle=0.1x"), "bad number"));
  EXPECT_TRUE(mentions(parseError("layer=2,prune=0.5,seed=1.5"), "bad number"));
  EXPECT_TRUE(mentions(parseError("layer=2,prune=0.5,seed=99999999999999999999"), "bad number"));
  EXPECT_TRUE(mentions(parseError("layer=0,prune=0.5"), "--ilsa layer must be >= 1: 'layer=0,prune=0.5'"));
  EXPECT_TRUE(mentions(parseError("layer=-3,prune=0.5"), "layer must be >= 1"));
  EXPECT_TRUE(mentions(parseError("layer=1,prune=1.5"), "--ilsa prune and recycle must be in [0, 1]"));
  EXPECT_TRUE(mentions(parseError("layer=1,prune=-0.1"), "must be in [0, 1]"));
  EXPECT_TRUE(mentions(parseError("layer=1,prune=nan"), "must be in [0, 1]"));
  EXPECT_TRUE(mentions(parseError("layer=+-1,prune=0.5"), "bad number"));
  EXPECT_TRUE(mentions(parseError("layer=1,prune=0.5,recycle=2"), "must be in [0, 1]"));
  EXPECT_TRUE(mentions(parseError("layer=1,prune=0.5,strategy=best"),
                       "--ilsa strategy must be one of ilsa, topk-only, random, per-view, fastv"));
}

TEST(Ilsa, AnchorsScoreTypes) {
  Dim L = sym("text_len") + Dim(96);
  Attrs segs = {{"visual_segments", tinySegments()}};
  EXPECT_EQ(infer("ILSAAnchors", {f32({1, L, 128}), i64({L})}, segs), "bool[text_len+96]");
  EXPECT_TRUE(mentions(rejection("ILSAAnchors", {f32({L, 128}), i64({L})}, segs), "h must be f32 of rank 3"));
  EXPECT_TRUE(mentions(rejection("ILSAAnchors", {f32({2, L, 128}), i64({L})}, segs), "batch of h"));
  EXPECT_TRUE(mentions(rejection("ILSAAnchors", {f32({1, 5, 8}), i64({6})}, segs), "sequence length"));
  EXPECT_TRUE(mentions(rejection("ILSAAnchors", {f32({1, L, 8}), f32({L})}, segs), "positions must be i64"));
  EXPECT_TRUE(
      mentions(rejection("ILSAAnchors", {f32({1, L, 8}), i64({L})}, {{"visual_segments", Ints{0, 4}}}),
               "visual_segments has 2 values"));
  EXPECT_TRUE(mentions(
      rejection("ILSAAnchors", {f32({1, L, 8}), i64({L})}, {{"visual_segments", Ints{0, 4, 0, 3, 4, 1}}}),
      "overlaps"));
  EXPECT_TRUE(mentions(rejection("ILSAAnchors", {f32({1, L, 8}), i64({L})}), "missing required attribute"));

  Attrs sc = {{"heads", int64_t{4}}, {"scale", 0.1767766952966369}};
  TensorType q = f32({1, L, 128});
  EXPECT_EQ(infer("ILSAScore", {q, q, TensorType(DType::Bool, {L})}, sc), "f32[text_len+96]");
  EXPECT_TRUE(
      mentions(rejection("ILSAScore", {q, f32({1, L, 64}), TensorType(DType::Bool, {L})}, sc), "width"));
  EXPECT_TRUE(mentions(rejection("ILSAScore", {q, q, i64({L})}, sc), "anchors must be bool"));
  EXPECT_TRUE(mentions(
      rejection("ILSAScore", {q, q, TensorType(DType::Bool, {L})}, {{"heads", int64_t{3}}, {"scale", 0.1}}),
      "not a multiple of heads"));
  EXPECT_TRUE(mentions(
      rejection("ILSAScore", {q, q, TensorType(DType::Bool, {L})}, {{"heads", int64_t{4}}, {"scale", -1.0}}),
      "scale must be"));

  Attrs ps = sc;
  ps["visual_segments"] = tinySegments();
  EXPECT_EQ(infer("ILSAProbeScore", {q, q, i64({L}), f32({1, 16})}, ps), "f32[text_len+96]");
  EXPECT_EQ(infer("ILSAProbeScore", {q, q, i64({L}), f32({16})}, ps), "f32[text_len+96]");
  EXPECT_TRUE(mentions(rejection("ILSAProbeScore", {q, q, i64({L}), f32({1, 32})}, ps), "inv_freq size"));
  EXPECT_TRUE(mentions(rejection("ILSAProbeScore", {q, q, i64({L}), f32({2, 16})}, ps), "leading dim"));
  EXPECT_TRUE(
      mentions(rejection("ILSAProbeScore", {f32({1, L, 12}), f32({1, L, 12}), i64({L}), f32({1})},
                         {{"heads", int64_t{4}}, {"scale", 0.5}, {"visual_segments", tinySegments()}}),
               "must be even"));
}

Attrs selectAttrs(const std::string &strategy, int64_t visual = 96, double prune = 0.35) {
  return {{"visual_segments", tinySegments()},
          {"visual", visual},
          {"prune", prune},
          {"recycle", 0.1},
          {"strategy", strategy}};
}

TEST(Ilsa, SelectTypes) {
  Dim t = sym("text_len"), L = t + Dim(96);
  TensorType score = f32({L}), h = f32({1, L, 128}), pos = i64({L});
  EXPECT_EQ(infer("ILSASelect", {score, h, pos}, selectAttrs("ilsa")), "i64[text_len+63]");
  EXPECT_EQ(infer("ILSASelect", {score, h, pos}, selectAttrs("fastv", 96, 0.6)), "i64[text_len+39]");
  EXPECT_EQ(infer("ILSASelect", {std::nullopt, h, pos}, selectAttrs("random")), "i64[text_len+63]");
  EXPECT_EQ(infer("ILSASelect", {score, h, pos}, selectAttrs("per-view", 96, 0.0)), "i64[text_len+96]");
  // A second ILSA layer: 63 survivors of 96 on a text_len+63 sequence.
  Dim L2 = t + Dim(63);
  EXPECT_EQ(infer("ILSASelect", {f32({L2}), f32({1, L2, 128}), i64({L2})}, selectAttrs("ilsa", 63, 0.6)),
            "i64[text_len+26]");
  EXPECT_EQ(infer("ILSASelect", {f32({120}), f32({1, 120, 8}), i64({120})}, selectAttrs("ilsa")), "i64[87]");

  EXPECT_TRUE(mentions(rejection("ILSASelect", {std::nullopt, h, pos}, selectAttrs("ilsa")),
                       "strategy \"ilsa\" needs the score operand"));
  EXPECT_TRUE(mentions(rejection("ILSASelect", {score, h, pos}, selectAttrs("random")), "takes no score"));
  EXPECT_TRUE(
      mentions(rejection("ILSASelect", {score, h, pos}, selectAttrs("best")), "unknown strategy \"best\""));
  EXPECT_TRUE(mentions(rejection("ILSASelect", {score, f32({L, 128}), pos}, selectAttrs("ilsa")),
                       "h must be f32 of rank 3"));
  EXPECT_TRUE(mentions(rejection("ILSASelect", {f32({1, L}), h, pos}, selectAttrs("ilsa")),
                       "score must be f32 of rank 1"));
  EXPECT_TRUE(mentions(rejection("ILSASelect", {score, h, i64({1, L})}, selectAttrs("ilsa")),
                       "positions must be i64"));
  EXPECT_TRUE(mentions(rejection("ILSASelect", {f32({L2}), h, pos}, selectAttrs("ilsa")), "sequence length"));
  EXPECT_TRUE(mentions(rejection("ILSASelect", {f32({50}), f32({1, 50, 8}), i64({50})}, selectAttrs("ilsa")),
                       "visual = 96 exceeds the sequence length 50"));
  // text_len may be 1: a text_len+40 sequence may be shorter than 96.
  Dim Ls = t + Dim(40);
  EXPECT_TRUE(mentions(rejection("ILSASelect", {f32({Ls}), f32({1, Ls, 8}), i64({Ls})}, selectAttrs("ilsa")),
                       "exceeds the sequence length text_len+40"));
  EXPECT_TRUE(mentions(rejection("ILSASelect", {score, h, pos}, selectAttrs("ilsa", 97)),
                       "exceeds the 96 positions of visual_segments"));
  EXPECT_TRUE(
      mentions(rejection("ILSASelect", {score, h, pos}, selectAttrs("ilsa", -1)), "must not be negative"));
  EXPECT_TRUE(
      mentions(rejection("ILSASelect", {score, h, pos}, selectAttrs("ilsa", 96, 1.5)), "prune must be in"));
  EXPECT_TRUE(mentions(rejection("ILSASelect", {h, pos}, selectAttrs("ilsa")), "expects 3 operands"));
  Attrs noVisual = selectAttrs("ilsa");
  noVisual.erase("visual");
  EXPECT_TRUE(
      mentions(rejection("ILSASelect", {score, h, pos}, noVisual), "missing required attribute 'visual'"));
}

// A small layout: text at 0 and 1, one view of 4 visual tokens at 2..5.
Attrs smallAttrs(const std::string &strategy, double prune, double recycle = 0.0) {
  return {{"visual_segments", Ints{2, 4, 0}},
          {"visual", int64_t{4}},
          {"prune", prune},
          {"recycle", recycle},
          {"strategy", strategy}};
}

TEST(Ilsa, SelectTiesGoToTheLowerIndex) {
  Tensor h = randn({1, 6, 3}, 1), pos = i64s({0, 1, 2, 3, 4, 5});
  Tensor s1 = f32s({6}, {9, 9, 0.3f, 0.5f, 0.5f, 0.1f});
  EXPECT_EQ(values<int64_t>(runOne("ILSASelect", {&s1, &h, &pos}, smallAttrs("topk-only", 0.5))),
            (Ints{0, 1, 3, 4}));
  Tensor s2 = f32s({6}, {0, 0, 0.5f, 0.2f, 0.5f, 0.5f});
  EXPECT_EQ(values<int64_t>(runOne("ILSASelect", {&s2, &h, &pos}, smallAttrs("fastv", 0.5))),
            (Ints{0, 1, 2, 4}));
  Tensor same = f32s({6}, {1, 1, 1, 1, 1, 1});
  EXPECT_EQ(values<int64_t>(runOne("ILSASelect", {&same, &h, &pos}, smallAttrs("ilsa", 0.25))),
            (Ints{0, 1, 2, 3, 4}));
  // Nothing pruned: every position, in order.
  EXPECT_EQ(values<int64_t>(runOne("ILSASelect", {&same, &h, &pos}, smallAttrs("ilsa", 0.0))),
            (Ints{0, 1, 2, 3, 4, 5}));
}

TEST(Ilsa, SelectRecyclesByDiversity) {
  // Tokens 2 and 3 point the same way, 4 the opposite way, 5 orthogonally:
  // d = 1 - (sum of the cosines to the others) / 3 = 1, 1, 5/3, 1.
  Tensor h = f32s({1, 6, 2}, {1, 1, 1, 1, 1, 0, 1, 0, -1, 0, 0, 1});
  Tensor pos = i64s({0, 1, 2, 3, 4, 5});
  Tensor s = f32s({6}, {0, 0, 0.9f, 0.8f, 0.1f, 0.2f});
  // Budget 2 = top 1 by score (2) + 1 recycled: the most diverse of the rest is 4.
  EXPECT_EQ(values<int64_t>(runOne("ILSASelect", {&s, &h, &pos}, smallAttrs("ilsa", 0.5, 0.5))),
            (Ints{0, 1, 2, 4}));
}

TEST(Ilsa, SelectRandomIsTorchRandperm) {
  // torch.randperm(10, generator=torch.Generator().manual_seed(3)) = [6, 0, 3, 7, 8, 5, 1, 9, 2, 4]
  Tensor h = randn({1, 12, 2}, 2), pos = i64s({0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11});
  Attrs a = {{"visual_segments", Ints{2, 10, 0}},
             {"visual", int64_t{10}},
             {"prune", 0.5},
             {"strategy", std::string("random")},
             {"seed", int64_t{3}}};
  EXPECT_EQ(values<int64_t>(run("ILSASelect", {nullptr, &h, &pos}, a).at(0)), (Ints{0, 1, 2, 5, 8, 9, 10}));
}

TEST(Ilsa, SelectChecksTheVisualCountAtRunTime) {
  Tensor h = randn({1, 6, 3}, 1), s = f32s({6}, {0, 0, 1, 2, 3, 4});
  Tensor pos = i64s({0, 1, 2, 3, 4, 9});  // 9 is text: only 3 visual tokens
  try {
    runOne("ILSASelect", {&s, &h, &pos}, smallAttrs("ilsa", 0.5));
    ADD_FAILURE() << "accepted";
  } catch (const Error &e) {
    EXPECT_TRUE(mentions(e.what(), "positions hold 3 visual tokens but the op was built for visual = 4"))
        << e.what();
  }
}

// End-relative visual_segments (etac/ir/Ilsa.h): [text T][view 0: 4][tag 1]
// [view 1: 4] is [-9, 4, 0, -4, 4, 1] for every T, and [T, 4, 0, T + 5, 4, 1]
// at one T.
Ints tailSegments() {
  return {-9, 4, 0, -4, 4, 1};
}
Ints staticTail(int64_t T) {
  return {T, 4, 0, T + 5, 4, 1};
}

TEST(Ilsa, EndRelativeSegmentTypes) {
  Dim t = sym("text_len"), L = t + Dim(9);
  Attrs segs = {{"visual_segments", tailSegments()}};
  EXPECT_EQ(infer("ILSAAnchors", {f32({1, L, 8}), i64({L})}, segs), "bool[text_len+9]");
  EXPECT_EQ(parseVisualSegments({0, 2, 0, -9, 4, 1}).size(), 2u);  // static, then end-relative
  auto rejected = [&](const Ints &attr, int64_t len) {
    return rejection("ILSAAnchors", {f32({1, len, 8}), i64({len})}, {{"visual_segments", attr}});
  };
  EXPECT_TRUE(mentions(rejected({-4, 4, 0, 0, 2, 1}, 12), "is static but follows an end-relative one"));
  EXPECT_TRUE(mentions(rejected({-3, 4, 0}, 12), "reaches past the end of the sequence"));
  EXPECT_TRUE(mentions(rejected({-4, 4, 0, -6, 2, 1}, 12), "overlaps or precedes"));
  // A constant length: resolved at type inference. 8 positions hold no [-9, 4).
  EXPECT_TRUE(
      mentions(rejected(tailSegments(), 8), "visual segment 0 (offset -9, length 4) lies outside the 8"));
  // A static segment [0, 6) and an end-relative [L0 - 4, L0) overlap at L0 = 9.
  EXPECT_TRUE(mentions(rejected({0, 6, 0, -4, 4, 1}, 9), "overlaps the one before it in a sequence of 9"));
  // A later layer: 4 of the 8 visual tokens left on text_len+5 positions, so
  // the original text_len+9 holds the segments; a constant length is checked:
  // 4 positions with 4 visual are an original 8, too short.
  Dim L2 = t + Dim(5);
  Attrs a = {{"visual_segments", tailSegments()}, {"visual", int64_t{4}}};
  EXPECT_EQ(infer("ILSAAnchors", {f32({1, L2, 8}), i64({L2})}, a), "bool[text_len+5]");
  EXPECT_EQ(infer("ILSAAnchors", {f32({1, 5, 8}), i64({5})}, a), "bool[5]");
  EXPECT_TRUE(
      mentions(rejection("ILSAAnchors", {f32({1, 4, 8}), i64({4})}, a), "lies outside the 8 positions"));
  // Static [0, 2) and an end-relative tail of 9 need 11 original positions:
  // text_len+5 (all 10 visual present) may have them, 10 never.
  Attrs b = {{"visual_segments", Ints{0, 2, 0, -9, 4, 1, -4, 4, 2}}};
  EXPECT_EQ(infer("ILSAAnchors", {f32({1, L2, 8}), i64({L2})}, b), "bool[text_len+5]");
  EXPECT_TRUE(mentions(rejection("ILSAAnchors", {f32({1, 10, 8}), i64({10})}, b),
                       "overlaps the one before it in a sequence of 10"));
}

// ILSA over two layers with end-relative segments gives the kept indices of
// the same layout given by static offsets at a fixed text length: the first
// layer on text T + 9 positions, the second on its survivors (original
// position ids, L = T + 1 + kept), as insert-ilsa wires it.
TEST(Ilsa, EndRelativeSegmentsMatchStaticOffsets) {
  for (int64_t T : {1, 3, 7}) {
    int64_t L = T + 9;
    Ints ids(L);
    for (int64_t i = 0; i < L; ++i) ids[i] = i;
    Tensor h = randn({1, L, 6}, 10 + T), q = randn({1, L, 8}, 20 + T), k = randn({1, L, 8}, 30 + T);
    Tensor pos = i64s(ids), invFreq = f32s({1, 2}, {1.0f, 0.1f});
    Ints kept[2];
    Floats probes[2];
    for (int form = 0; form < 2; ++form) {
      Ints segs = form ? tailSegments() : staticTail(T);
      Tensor anchors = runOne("ILSAAnchors", {&h, &pos}, {{"visual_segments", segs}});
      Tensor score = runOne("ILSAScore", {&q, &k, &anchors}, {{"heads", int64_t{2}}, {"scale", 0.5}});
      Tensor probe = runOne("ILSAProbeScore", {&q, &k, &pos, &invFreq},
                            {{"heads", int64_t{2}}, {"scale", 0.5}, {"visual_segments", segs}});
      Attrs sel = {{"visual_segments", segs},
                   {"visual", int64_t{8}},
                   {"prune", 0.5},
                   {"recycle", 0.25},
                   {"strategy", std::string("ilsa")}};
      Tensor k1 = runOne("ILSASelect", {&score, &h, &pos}, sel);
      sel["strategy"] = std::string("per-view");
      Tensor kv = runOne("ILSASelect", {&probe, &h, &pos}, sel);
      // The second layer: positions and a new stream at the survivors.
      Ints survivors;
      for (int64_t i : values<int64_t>(k1)) survivors.push_back(ids[i]);
      int64_t L2 = static_cast<int64_t>(survivors.size());
      EXPECT_EQ(L2, T + 1 + 4);
      Tensor pos2 = i64s(survivors), h2 = randn({1, L2, 6}, 40 + T);
      Tensor a2 = runOne("ILSAAnchors", {&h2, &pos2}, {{"visual_segments", segs}, {"visual", int64_t{4}}});
      Tensor s2 = runOne("ILSAScore", {&h2, &h2, &a2}, {{"heads", int64_t{2}}, {"scale", 0.5}});
      sel = {{"visual_segments", segs},
             {"visual", int64_t{4}},
             {"prune", 0.5},
             {"recycle", 0.0},
             {"strategy", std::string("ilsa")}};
      Tensor k2 = runOne("ILSASelect", {&s2, &h2, &pos2}, sel);
      for (const Tensor *t : {&anchors, &k1, &kv, &a2, &k2}) {
        Ints v = t->dtype() == DType::Bool ? Ints() : values<int64_t>(*t);
        if (t->dtype() == DType::Bool)
          for (bool b : values<bool>(*t)) v.push_back(b);
        kept[form].insert(kept[form].end(), v.begin(), v.end());
        kept[form].push_back(-1);
      }
      probes[form] = values<float>(probe);
    }
    EXPECT_EQ(kept[1], kept[0]) << "text_len " << T;
    EXPECT_EQ(probes[1], probes[0]) << "text_len " << T;
  }
}

TEST(Ilsa, EndRelativeSegmentsCheckTheLengthAtRunTime) {
  // Unknown length in the types: the kernel resolves [-9, 4) against 6 positions.
  Tensor h = randn({1, 6, 2}, 1), pos = i64s({0, 1, 2, 3, 4, 5});
  try {
    runOne("ILSAAnchors", {&h, &pos}, {{"visual_segments", tailSegments()}});
    ADD_FAILURE() << "accepted";
  } catch (const Error &e) {
    EXPECT_TRUE(mentions(e.what(), "lies outside the 6 positions")) << e.what();
  }
  // With visual = 2 of 13 positions the original length is 19: [10, 14) and
  // [15, 19); positions [0, 13) hold 3 visual tokens there, not the 2 the op says.
  Ints ids(13);
  for (int64_t i = 0; i < 13; ++i) ids[i] = i;
  Tensor h13 = randn({1, 13, 2}, 2), pos13 = i64s(ids);
  try {
    runOne("ILSAAnchors", {&h13, &pos13}, {{"visual_segments", tailSegments()}, {"visual", int64_t{2}}});
    ADD_FAILURE() << "accepted";
  } catch (const Error &e) {
    EXPECT_TRUE(mentions(e.what(), "positions hold 3 visual tokens but the op was built for visual = 2"))
        << e.what();
  }
}

TEST(Ilsa, AnchorsAndProbeByHand) {
  // Text rows 0 and 1, visual rows 2 and 3 (positions 2, 3 in the segment).
  // h_V h_T^T = [[2, 0], [2, 0]]: text 0 takes most of the mass, it alone is an anchor.
  Tensor h = f32s({1, 4, 2}, {1, 0, 0, 1, 2, 0, 2, 0}), pos = i64s({0, 1, 2, 3});
  Attrs segs = {{"visual_segments", Ints{2, 2, 0}}};
  EXPECT_EQ(values<bool>(runOne("ILSAAnchors", {&h, &pos}, segs)),
            (std::vector<bool>{true, false, false, false}));
  // Equal columns: no m_t is above the mean, so every text position is an anchor.
  Tensor hEq = f32s({1, 4, 2}, {1, 0, 1, 0, 2, 0, 2, 0});
  EXPECT_EQ(values<bool>(runOne("ILSAAnchors", {&hEq, &pos}, segs)),
            (std::vector<bool>{true, true, false, false}));

  // The probe row is the last text position (index 1 here, position 1); keys
  // after it are masked. At positions 0 and 1 with inv_freq 0 RoPE is the
  // identity: one head, q_1 = [1, 0], k = [[1, 0], [0, 0], ...], scale 1:
  // softmax([1, 0]) over keys 0 and 1.
  Tensor q = f32s({1, 4, 2}, {0, 0, 1, 0, 5, 5, 5, 5}), k = f32s({1, 4, 2}, {1, 0, 0, 0, 9, 9, 9, 9});
  Tensor invFreq = f32s({1, 1}, {0});
  Tensor p = runOne("ILSAProbeScore", {&q, &k, &pos, &invFreq},
                    {{"heads", int64_t{1}}, {"scale", 1.0}, {"visual_segments", Ints{2, 2, 0}}});
  float e = std::exp(1.0f);
  expectNear(p, {e / (e + 1), 1 / (e + 1), 0, 0});
}

}  // namespace
