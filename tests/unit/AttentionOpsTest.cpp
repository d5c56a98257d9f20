// RotaryEmbedding, Attention and Positions (ir/lib/ops/Etac.cpp): type
// functions, and kernels against a naive reference written here from the
// definitions (double accumulation, one head at a time), at odd sizes.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "OpTestUtil.h"

using namespace etac;
using namespace etac::test;

namespace {

// Naive RoPE of one row x[0, d) at position p, in float like the export.
std::vector<double> ropeRow(const float *x, int64_t d, int64_t p, const float *invFreq) {
  std::vector<double> y(d);
  int64_t half = d / 2;
  for (int64_t i = 0; i < d; ++i) {
    float angle = static_cast<float>(p) * invFreq[i % half];
    double rot = i < half ? -x[i + half] : x[i - half];
    y[i] = x[i] * std::cos(angle) + rot * std::sin(angle);
  }
  return y;
}

struct AttnCase {
  int64_t b, lq, lk, h, dk, dv;
  bool causal, rope, mask;
};

// softmax(scale q k^T + mask) v per batch and head, from the definition.
std::vector<double> naiveAttention(const AttnCase &c, const Tensor &q, const Tensor &k, const Tensor &v,
                                   const Tensor *mask, const Tensor *pos, const Tensor *invFreq,
                                   double scale) {
  std::vector<double> out(c.b * c.lq * c.h * c.dv);
  const float *Q = q.data<float>(), *K = k.data<float>(), *V = v.data<float>();
  for (int64_t b = 0; b < c.b; ++b)
    for (int64_t h = 0; h < c.h; ++h)
      for (int64_t i = 0; i < c.lq; ++i) {
        const float *qi = Q + (b * c.lq + i) * c.h * c.dk + h * c.dk;
        std::vector<double> qr(qi, qi + c.dk);
        if (c.rope) qr = ropeRow(qi, c.dk, pos->data<int64_t>()[i], invFreq->data<float>());
        std::vector<double> s(c.lk);
        double max = -INFINITY;
        for (int64_t j = 0; j < c.lk; ++j) {
          const float *kj = K + (b * c.lk + j) * c.h * c.dk + h * c.dk;
          std::vector<double> kr(kj, kj + c.dk);
          if (c.rope) kr = ropeRow(kj, c.dk, pos->data<int64_t>()[j], invFreq->data<float>());
          double dot = 0;
          for (int64_t e = 0; e < c.dk; ++e) dot += qr[e] * kr[e];
          s[j] = scale * dot;
          if (mask) s[j] += mask->data<float>()[i * c.lk + j];  // mask [Lq, Lk]
          if (c.causal && j > i) s[j] = -INFINITY;
          max = std::max(max, s[j]);
        }
        double sum = 0;
        for (double &x : s) sum += x = std::exp(x - max);
        for (int64_t e = 0; e < c.dv; ++e) {
          double acc = 0;
          for (int64_t j = 0; j < c.lk; ++j)
            acc += s[j] / sum * V[(b * c.lk + j) * c.h * c.dv + h * c.dv + e];
          out[(b * c.lq + i) * c.h * c.dv + h * c.dv + e] = acc;
        }
      }
  return out;
}

void expectMatches(const Tensor &t, const std::vector<double> &ref, double tol = 1e-5) {
  ASSERT_EQ(static_cast<size_t>(t.numel()), ref.size());
  for (size_t i = 0; i < ref.size(); ++i) EXPECT_NEAR(t.data<float>()[i], ref[i], tol) << "element " << i;
}

Tensor invFreqOf(int64_t d) {
  Floats f;
  for (int64_t i = 0; i < d / 2; ++i) f.push_back(static_cast<float>(std::pow(10000.0, -2.0 * i / d)));
  return f32s({d / 2}, f);
}

TEST(AttentionOps, TypeFunctions) {
  Dim n = sym("n"), L = sym("n") + 96;
  EXPECT_EQ(infer("RotaryEmbedding", {f32({1, 4, L, 32}), i64({L}), f32({16})}), "f32[1,4,n+96,32]");
  EXPECT_EQ(infer("RotaryEmbedding", {f32({n, 6}), i64({n}), f32({1, 3})}), "f32[n,6]");
  EXPECT_TRUE(mentions(rejection("RotaryEmbedding", {f32({5, 7}), i64({5}), f32({3})}), "even"));
  EXPECT_TRUE(mentions(rejection("RotaryEmbedding", {f32({5, 8}), i64({5}), f32({3})}), "inv_freq size"));
  EXPECT_TRUE(mentions(rejection("RotaryEmbedding", {f32({5, 8}), i64({4}), f32({4})}), "positions length"));
  EXPECT_TRUE(mentions(rejection("RotaryEmbedding", {f32({8}), i64({8}), f32({4})}), "rank >= 2"));

  Attrs a = {{"heads", int64_t{4}}, {"scale", 0.25}};
  EXPECT_EQ(infer("Attention", {f32({1, L, 128}), f32({1, L, 128}), f32({1, L, 64})}, a), "f32[1,n+96,64]");
  EXPECT_EQ(infer("Attention", {f32({2, 8, 64}), f32({2, L, 64}), f32({2, L, 64}), f32({1, 4, 8, L})}, a),
            "f32[2,8,64]");
  Attrs causal = {{"heads", int64_t{4}}, {"scale", 0.25}, {"causal", int64_t{1}}};
  EXPECT_EQ(infer("Attention",
                  {f32({1, L, 128}), f32({1, L, 128}), f32({1, L, 128}), std::nullopt, i64({L}), f32({16})},
                  causal),
            "f32[1,n+96,128]");
  EXPECT_TRUE(mentions(rejection("Attention", {f32({1, 8, 60}), f32({1, 8, 60}), f32({1, 8, 60})},
                                 {{"heads", int64_t{7}}, {"scale", 1.0}}),
                       "divisible"));
  EXPECT_TRUE(mentions(rejection("Attention", {f32({1, 8, 64}), f32({1, 9, 64}), f32({1, 9, 64})}, causal),
                       "query and key lengths"));
  EXPECT_TRUE(mentions(rejection("Attention", {f32({1, 8, 64}), f32({1, 8, 32}), f32({1, 8, 64})}, a),
                       "feature size"));
  EXPECT_TRUE(
      mentions(rejection("Attention", {f32({1, 8, 64}), f32({1, 8, 64}), f32({1, 8, 64}), f32({3, 8, 8})}, a),
               "mask"));
  EXPECT_TRUE(mentions(
      rejection("Attention", {f32({1, 8, 64}), f32({1, 8, 64}), f32({1, 8, 64}), std::nullopt, i64({8})}, a),
      "go together"));
  EXPECT_TRUE(mentions(
      rejection("Attention", {f32({1, 8, 64}), f32({1, 8, 64}), f32({1, 8, 64})}, {{"heads", int64_t{4}}}),
      "scale"));

  // Packed q, k, v (pack-qkv): column blocks of operand 0.
  Attrs packed = a;
  packed["packed"] = std::vector<int64_t>{128, 128, 64};
  EXPECT_EQ(infer("Attention", {f32({1, L, 320}), std::nullopt, std::nullopt}, packed), "f32[1,n+96,64]");
  EXPECT_TRUE(mentions(rejection("Attention", {f32({1, 8, 300}), std::nullopt, std::nullopt}, packed),
                       "do not add up"));
  EXPECT_TRUE(mentions(rejection("Attention", {f32({1, 8, 320}), f32({1, 8, 128}), std::nullopt}, packed),
                       "must be absent"));
  packed["packed"] = std::vector<int64_t>{128, 192};
  EXPECT_TRUE(mentions(rejection("Attention", {f32({1, 8, 320}), std::nullopt, std::nullopt}, packed),
                       "three positive widths"));

  EXPECT_EQ(infer("Positions", {f32({1, L, 8})}, {{"axis", int64_t{1}}}), "i64[n+96]");
  EXPECT_EQ(infer("Positions", {f32({3, 5})}, {{"axis", int64_t{-1}}}), "i64[5]");
  EXPECT_TRUE(mentions(rejection("Positions", {f32({3, 5})}, {{"axis", int64_t{2}}}), "axis"));
}

TEST(AttentionOps, RotaryEmbeddingMatchesNaive) {
  for (int64_t d : {2, 6, 10}) {
    int64_t rows = 3, len = 5;  // x [3, 5, d], odd sizes
    Tensor x = randn({rows, len, d}, 11 + d), inv = invFreqOf(d), pos = i64s({0, 1, 2, 3, 7});
    Tensor y = runOne("RotaryEmbedding", {&x, &pos, &inv});
    std::vector<double> ref;
    for (int64_t r = 0; r < rows * len; ++r) {
      std::vector<double> row =
          ropeRow(x.data<float>() + r * d, d, pos.data<int64_t>()[r % len], inv.data<float>());
      ref.insert(ref.end(), row.begin(), row.end());
    }
    expectMatches(y, ref);
    Tensor inv2 = inv.reshaped({1, d / 2});  // the [1, d/2] spelling
    expectClose(runOne("RotaryEmbedding", {&x, &pos, &inv2}), y, 0);
  }
}

TEST(AttentionOps, AttentionMatchesNaive) {
  const std::vector<AttnCase> cases = {
      {1, 5, 5, 1, 3, 3, false, false, false}, {2, 3, 7, 3, 5, 2, false, false, true},
      {1, 7, 7, 2, 4, 3, true, false, false},  {2, 5, 5, 3, 6, 5, true, true, false},
      {1, 6, 6, 2, 2, 4, false, true, true},
  };
  uint64_t seed = 100;
  for (const AttnCase &c : cases) {
    SCOPED_TRACE(testing::Message() << "b" << c.b << " lq" << c.lq << " lk" << c.lk << " h" << c.h
                                    << " causal" << c.causal << " rope" << c.rope << " mask" << c.mask);
    Tensor q = randn({c.b, c.lq, c.h * c.dk}, ++seed), k = randn({c.b, c.lk, c.h * c.dk}, ++seed),
           v = randn({c.b, c.lk, c.h * c.dv}, ++seed), mask = randn({c.lq, c.lk}, ++seed);
    Tensor pos = i64s(std::vector<int64_t>(c.lq)), inv = invFreqOf(c.dk);
    for (int64_t i = 0; i < c.lq; ++i) pos.data<int64_t>()[i] = 2 * i + 1;
    double scale = 1 / std::sqrt(static_cast<double>(c.dk));
    Attrs attrs = {{"heads", c.h}, {"scale", scale}, {"causal", int64_t{c.causal}}};
    std::vector<const Tensor *> ins = {&q, &k, &v, c.mask ? &mask : nullptr};
    if (c.rope) ins.insert(ins.end(), {&pos, &inv});
    while (!ins.back()) ins.pop_back();
    Tensor y = runOne("Attention", ins, attrs);
    expectMatches(y, naiveAttention(c, q, k, v, c.mask ? &mask : nullptr, &pos, &inv, scale));
    // The same with q, k, v packed side by side in one operand: the same result.
    Tensor qkv(DType::F32, {c.b, c.lq, c.h * (2 * c.dk + c.dv)});
    if (c.lq == c.lk) {
      for (int64_t r = 0; r < c.b * c.lq; ++r) {
        float *dst = qkv.data<float>() + r * qkv.dim(2);
        for (const Tensor *t : {&q, &k, &v}) {
          int64_t w = t->dim(2);
          std::copy(t->data<float>() + r * w, t->data<float>() + (r + 1) * w, dst);
          dst += w;
        }
      }
      Attrs pa = attrs;
      pa["packed"] = std::vector<int64_t>{c.h * c.dk, c.h * c.dk, c.h * c.dv};
      std::vector<const Tensor *> pins = ins;
      pins[0] = &qkv, pins[1] = pins[2] = nullptr;
      expectClose(runOne("Attention", pins, pa), y, 0);
    }
  }
}

TEST(AttentionOps, CausalMatchesMinusInfMask) {
  // causal=1 is the additive mask -inf above the diagonal.
  Tensor q = randn({1, 4, 6}, 1), k = randn({1, 4, 6}, 2), v = randn({1, 4, 6}, 3);
  Tensor mask(DType::F32, {4, 4});
  for (int64_t i = 0; i < 4; ++i)
    for (int64_t j = i + 1; j < 4; ++j) mask.data<float>()[i * 4 + j] = -INFINITY;
  Attrs a = {{"heads", int64_t{2}}, {"scale", 0.5}};
  Attrs c = {{"heads", int64_t{2}}, {"scale", 0.5}, {"causal", int64_t{1}}};
  expectClose(runOne("Attention", {&q, &k, &v}, c), runOne("Attention", {&q, &k, &v, &mask}, a), 1e-6);
}

TEST(AttentionOps, Positions) {
  Tensor x = randn({2, 3, 5}, 1);
  EXPECT_EQ(values<int64_t>(runOne("Positions", {&x}, {{"axis", int64_t{2}}})),
            (std::vector<int64_t>{0, 1, 2, 3, 4}));
  EXPECT_EQ(values<int64_t>(runOne("Positions", {&x}, {{"axis", int64_t{-2}}})),
            (std::vector<int64_t>{0, 1, 2}));
}

}  // namespace

namespace {

// k [B, L, G*d] with each head repeated `group` times: [B, L, G*group*d]
// (HF's repeat_kv: query head h reads kv head h / group).
Tensor repeatKv(const Tensor &k, int64_t kvHeads, int64_t group) {
  int64_t b = k.dim(0), l = k.dim(1), d = k.dim(2) / kvHeads;
  Tensor r(DType::F32, {b, l, kvHeads * group * d});
  for (int64_t i = 0; i < b * l; ++i)
    for (int64_t h = 0; h < kvHeads * group; ++h)
      for (int64_t e = 0; e < d; ++e)
        r.data<float>()[(i * kvHeads * group + h) * d + e] =
            k.data<float>()[(i * kvHeads + h / group) * d + e];
  return r;
}

// GPT-J's rotate_every_two RoPE of one row, from its definition:
// out[2i] = x[2i] c_i - x[2i+1] s_i, out[2i+1] = x[2i+1] c_i + x[2i] s_i.
std::vector<double> interleavedRow(const float *x, int64_t d, int64_t p, const float *invFreq) {
  std::vector<double> y(d);
  for (int64_t i = 0; i < d / 2; ++i) {
    float angle = static_cast<float>(p) * invFreq[i];
    double c = std::cos(angle), s = std::sin(angle);
    y[2 * i] = x[2 * i] * c - x[2 * i + 1] * s;
    y[2 * i + 1] = x[2 * i + 1] * c + x[2 * i] * s;
  }
  return y;
}

}  // namespace

TEST(AttentionOps, GroupedQueryTypes) {
  Dim L = Dim::symbol("n");
  Attrs a = {{"heads", int64_t{4}}, {"scale", 0.5}, {"kv_heads", int64_t{2}}};
  EXPECT_EQ(infer("Attention", {f32({1, L, 32}), f32({1, L, 16}), f32({1, L, 12})}, a), "f32[1,n,24]");
  EXPECT_TRUE(mentions(rejection("Attention", {f32({1, 8, 32}), f32({1, 8, 16}), f32({1, 8, 16})},
                                 {{"heads", int64_t{4}}, {"scale", 0.5}, {"kv_heads", int64_t{3}}}),
                       "kv_heads"));
  EXPECT_TRUE(
      mentions(rejection("Attention", {f32({1, 8, 32}), f32({1, 8, 8}), f32({1, 8, 16})}, a), "head size"));
  EXPECT_TRUE(
      mentions(rejection("RotaryEmbedding", {f32({5, 8}), i64({5}), f32({4})}, {{"interleaved", int64_t{2}}}),
               "interleaved"));
}

TEST(AttentionOps, GroupedQueryIsRepeatedKv) {
  // kv_heads = G is attention over k and v with each head repeated H/G times.
  for (bool rope : {false, true}) {
    int64_t b = 2, l = 5, h = 6, g = 2, d = 4;
    Tensor q = randn({b, l, h * d}, 31), k = randn({b, l, g * d}, 32), v = randn({b, l, g * 3}, 33);
    Tensor pos = i64s({0, 2, 3, 5, 9}), inv = invFreqOf(d);
    Attrs attrs = {{"heads", h}, {"scale", 0.4}, {"causal", int64_t{1}}, {"kv_heads", g}};
    Attrs dense = {{"heads", h}, {"scale", 0.4}, {"causal", int64_t{1}}};
    Tensor kr = repeatKv(k, g, h / g), vr = repeatKv(v, g, h / g);
    std::vector<const Tensor *> ins = {&q, &k, &v}, ref = {&q, &kr, &vr};
    if (rope) {
      ins.insert(ins.end(), {nullptr, &pos, &inv});
      ref.insert(ref.end(), {nullptr, &pos, &inv});
    }
    Tensor y = runOne("Attention", ins, attrs);
    AttnCase c{b, l, l, h, d, 3, true, rope, false};
    expectMatches(y, naiveAttention(c, q, kr, vr, nullptr, &pos, &inv, 0.4));
    expectClose(y, runOne("Attention", ref, dense), 0);
  }
}

TEST(AttentionOps, InterleavedRopeMatchesGptJ) {
  int64_t rows = 3, len = 5, d = 6;
  Tensor x = randn({rows, len, d}, 41), inv = invFreqOf(d), pos = i64s({0, 1, 4, 5, 8});
  Tensor y = runOne("RotaryEmbedding", {&x, &pos, &inv}, {{"interleaved", int64_t{1}}});
  std::vector<double> ref;
  for (int64_t r = 0; r < rows * len; ++r) {
    std::vector<double> row =
        interleavedRow(x.data<float>() + r * d, d, pos.data<int64_t>()[r % len], inv.data<float>());
    ref.insert(ref.end(), row.begin(), row.end());
  }
  expectMatches(y, ref);
  // Attention's interleaved RoPE is that rotation of each q and k head.
  int64_t h = 2;
  Tensor q = randn({1, len, h * d}, 42), k = randn({1, len, h * d}, 43), v = randn({1, len, h * d}, 44);
  auto rotated = [&](const Tensor &t) {
    Tensor heads = t.reshaped({len, h, d});
    Tensor out(DType::F32, {1, len, h * d});
    for (int64_t i = 0; i < len; ++i)
      for (int64_t j = 0; j < h; ++j) {
        std::vector<double> row = interleavedRow(heads.data<float>() + (i * h + j) * d, d,
                                                 pos.data<int64_t>()[i], inv.data<float>());
        for (int64_t e = 0; e < d; ++e) out.data<float>()[(i * h + j) * d + e] = static_cast<float>(row[e]);
      }
    return out;
  };
  Tensor qr = rotated(q), kr = rotated(k);
  Attrs a = {{"heads", h}, {"scale", 0.3}, {"causal", int64_t{1}}, {"interleaved", int64_t{1}}};
  Attrs plain = {{"heads", h}, {"scale", 0.3}, {"causal", int64_t{1}}};
  expectClose(runOne("Attention", {&q, &k, &v, nullptr, &pos, &inv}, a),
              runOne("Attention", {&qr, &kr, &v}, plain), 1e-5);
}

TEST(AttentionOps, IlsaScoreGroupedQuery) {
  // ILSAScore with kv_heads scores each query head against its kv group's k.
  int64_t l = 6, h = 4, g = 2, d = 3;
  Tensor q = randn({1, l, h * d}, 51), k = randn({1, l, g * d}, 52);
  Tensor anchors(DType::Bool, {l});
  for (int64_t i = 0; i < l; ++i) anchors.data<bool>()[i] = i % 2 == 1;
  Tensor kr = repeatKv(k, g, h / g);
  expectClose(runOne("ILSAScore", {&q, &k, &anchors}, {{"heads", h}, {"scale", 0.5}, {"kv_heads", g}}),
              runOne("ILSAScore", {&q, &kr, &anchors}, {{"heads", h}, {"scale", 0.5}}), 0);
}
