// ILSA (the paper's Intra-LLM Sparse Aggregator, models/README.md "ILSA
// reference"): the rules that its ops (ir/lib/ops/Ilsa.cpp), their kernels
// (ir/eval/kernels/Ilsa.cpp) and the --ilsa spec (passes/IlsaSpec.h) share, so
// that each is written once.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "etac/runtime/IlsaBudget.h"

namespace etac {

// The budget rules (etac/runtime/IlsaBudget.h, header-only, shared with the
// generated library's runtime).
using rt::ilsaBudget;
using rt::IlsaBudget;
using rt::ilsaFloorFrac;
using rt::kIlsaDefaultRecycle;

// rt::ilsaSplitBudget over a vector of per-view token counts (sum > 0).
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
//
// Offsets are static, or relative to the END of the original sequence when
// the segment follows text of dynamic length (the visual tokens come after
// text_len text tokens): an offset o < 0 means L0 + o, where L0 is the length
// of the original (unpruned) sequence, so that the segment covers original
// position ids [L0 + o, L0 + o + length). ILSA keeps every text token, so an
// op that sees L current positions of which `visual` are visual (its
// `visual` attribute, default: all the segments' positions) resolves
//   L0 = L - visual + (sum of the segments' lengths)
// at run time: at a second ILSA layer (L = text_len + kept) L0 is still the
// original text_len + V, and the survivors' original ids fall in the same
// segments. Static segments come first, then the end-relative ones, each
// group ascending and disjoint; o + length <= 0 for an end-relative one.
struct IlsaSegment {
  int64_t offset, length, view;
};
// Parses and checks the attribute (a multiple of 3 values, length >= 1,
// view >= 0, segments in the order above, an end-relative segment ending by
// the end); throws etac::Error with a message saying what is wrong, without
// context.
std::vector<IlsaSegment> parseVisualSegments(const std::vector<int64_t> &attr);
// Whether some segment is end-relative (offset < 0).
bool ilsaEndRelative(const std::vector<IlsaSegment> &segs);
// Total positions of the segments (the original visual token count).
int64_t ilsaCapacity(const std::vector<IlsaSegment> &segs);
// L0 for L current positions of which `visual` are visual (see above).
int64_t ilsaOriginalLength(const std::vector<IlsaSegment> &segs, int64_t L, int64_t visual);
// The segments with absolute offsets in a sequence of original length L0;
// throws etac::Error if a segment lies outside [0, L0) or two overlap.
std::vector<IlsaSegment> resolveVisualSegments(const std::vector<IlsaSegment> &segs, int64_t L0);
// The view of position id `pos` in resolved segments, -1 for text.
int64_t ilsaViewOf(const std::vector<IlsaSegment> &segs, int64_t pos);

}  // namespace etac
