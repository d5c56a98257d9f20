// ILSA for generated code: the Intra-LLM Sparse Aggregator's scoring and
// selection (semantics: models/README.md "ILSA reference"; the IR ops in
// ir/lib/ops/Ilsa.cpp, whose evaluator kernels are the independent
// reference these are tested against). Plain C++, float32 scoring, no heap
// allocation: every function works in caller-provided scratch memory whose
// size the *ScratchBytes functions give. Tensors are dense row-major;
// batch is 1 (h[L, D], q/k[L, H*d]).
#pragma once

#include <cstddef>
#include <cstdint>

namespace etac::rt {

// The visual segments [offset, length, view] x count of the token layout, by
// original position id; a position id outside them is text (view -1). An
// offset o < 0 is relative to the end of the original sequence (visual tokens
// after text of dynamic length, etac/ir/Ilsa.h): it means L0 + o with
// L0 = L - visual + (sum of the lengths) for L current positions of which
// `visual` are visual (-1: all the segments' positions). Every function below
// resolves it from its L and fails (returns false) if a segment then lies
// outside [0, L0), or if the positions hold another number of visual tokens
// than `visual` (given, or with end-relative segments).
struct IlsaLayout {
  const int64_t *segments;
  int count;
  int64_t visual = -1;
  int64_t end = 0;  // L0, set by resolve()
  // Sets end for L current positions; false (with a message in err, if not
  // null) if a segment lies outside [0, end) or overlaps the one before.
  bool resolve(int64_t L, char *err, size_t errLen);
  // Whether `visual` must match the positions (given, or end-relative segments).
  bool countsVisual() const;
  int64_t viewOf(int64_t position) const;  // after resolve()
  int64_t views() const;                   // 1 + the largest view id
};

// Stage 0: anchors[t] for the text positions whose mean (over the visual
// rows) softmax(H_V H_T^T) share exceeds the mean of those means; every text
// position when none does or there is no visual row. False if the layout
// does not fit (IlsaLayout). Runs on parallelFor (Parallel.h), as does
// ilsaScore.
size_t ilsaAnchorsScratchBytes(int64_t L);
bool ilsaAnchors(const float *h, int64_t L, int64_t D, const int64_t *positions, const IlsaLayout &layout,
                 void *scratch, bool *anchors);

// Stage 1: score[j] = mean over heads and anchor rows a of
// softmax_j(scale q_a . k_j), no RoPE, no mask. q has `heads` heads, k has
// kvHeads (heads a multiple of it; query head h reads k head h / (heads /
// kvHeads)). False if there is no anchor.
size_t ilsaScoreScratchBytes(int64_t L, int64_t heads);
bool ilsaScore(const float *q, const float *k, const bool *anchors, int64_t L, int64_t heads, int64_t kvHeads,
               int64_t headDim, float scale, void *scratch, float *score);

// fastv: the head-mean causal RoPE'd attention row of the last text position.
// False if there is no text position or the layout does not fit.
size_t ilsaProbeScoreScratchBytes(int64_t L, int64_t headDim);
bool ilsaProbeScore(const float *q, const float *k, const int64_t *positions, const float *invFreq, int64_t L,
                    int64_t heads, int64_t headDim, float scale, const IlsaLayout &layout, void *scratch,
                    float *score);

enum class IlsaStrategy { Ilsa, TopkOnly, Random, PerView, FastV };

struct IlsaSelectParams {
  IlsaLayout layout;
  int64_t visual;  // visual tokens present (V)
  double prune, recycle;
  IlsaStrategy strategy;
  int64_t seed;
};

// The number of positions ILSASelect keeps out of L: L - V + kept.
int64_t ilsaKeptLength(int64_t L, const IlsaSelectParams &p);
size_t ilsaSelectScratchBytes(int64_t L, int64_t D, const IlsaSelectParams &p);
// Writes the kept positions, ascending, to kept[ilsaKeptLength(L, p)].
// `score` may be null for Random. False (with a message in err) if the
// layout does not fit L or the positions do not hold p.visual visual tokens.
bool ilsaSelect(const float *score, const float *h, const int64_t *positions, int64_t L, int64_t D,
                const IlsaSelectParams &p, void *scratch, int64_t *kept, char *err, size_t errLen);

}  // namespace etac::rt
