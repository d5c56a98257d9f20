// ILSA (the paper's Intra-LLM Sparse Aggregator, models/README.md "ILSA
// reference"): the rules that its ops (ir/lib/ops/Ilsa.cpp), their kernels
// (ir/eval/kernels/Ilsa.cpp) and the --ilsa spec (passes/IlsaSpec.h) share, so
// that each is written once.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace etac {

// floor(frac * n) with a 1e-9 guard, so that e.g. 0.29 * 100 gives 29, not 28.
int64_t ilsaFloorFrac(double frac, int64_t n);

// The budget of one ILSA layer with `visual` visual tokens present: `kept`
// visual tokens survive, `K` of them chosen by score and `kRec` recycled by
// diversity (kept = K + kRec).
struct IlsaBudget {
  int64_t kept, K, kRec;
};
IlsaBudget ilsaBudget(double prune, double recycle, int64_t visual);

// Largest-remainder split of `total` proportionally to `counts` (the per-view
// strategy): floor(total * n_v / sum), the leftover one each to the largest
// remainders, ties to the lower index.
std::vector<int64_t> ilsaSplitBudget(int64_t total, const std::vector<int64_t> &counts);

// The selection strategies, and whether one ranks by a score operand (all but
// "random").
const std::vector<std::string> &ilsaStrategies();
bool isIlsaStrategy(const std::string &s);
bool ilsaStrategyUsesScore(const std::string &s);

// The static layout attribute `visual_segments` = [offset, length, view, ...]:
// the visual segments of the original sequence, by position id. A position id
// outside every segment is text (view -1). ILSA gathers position ids, so a
// token's view follows from its original position however often it was pruned.
struct IlsaSegment {
  int64_t offset, length, view;
};
// Parses and checks the attribute (a multiple of 3 values, offset >= 0,
// length >= 1, view >= 0, segments ascending and disjoint); throws etac::Error
// with a message saying what is wrong, without context.
std::vector<IlsaSegment> parseVisualSegments(const std::vector<int64_t> &attr);
// The view of position id `pos`, -1 for text.
int64_t ilsaViewOf(const std::vector<IlsaSegment> &segs, int64_t pos);

}  // namespace etac
