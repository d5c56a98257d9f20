// ILSA's budget rules, written once (header-only): how many visual tokens a
// layer keeps, how many of them diversity recycles, and the per-view split.
// The ILSA op definitions and the reference evaluator (ir/, through
// etac/ir/Ilsa.h), the --ilsa pass and the generated library's ILSASelect
// (runtime/src/Ilsa.cpp) all use these, so a compiled model and its
// reference cannot disagree on a budget. Semantics: models/README.md, "ILSA
// reference".
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace etac::rt {

// R, the fraction of the kept budget filled by diversity recycling, when a
// spec or an op does not say.
constexpr double kIlsaDefaultRecycle = 0.1;

// floor(frac * n) with a 1e-9 guard, so that e.g. 0.29 * 100 gives 29, not 28.
inline int64_t ilsaFloorFrac(double frac, int64_t n) {
  return static_cast<int64_t>(std::floor(frac * static_cast<double>(n) + 1e-9));
}

// The budget of one ILSA layer with `visual` visual tokens present: `kept`
// visual tokens survive, `K` of them chosen by score and `kRec` recycled by
// diversity (kept = K + kRec; topk-only recycles none).
struct IlsaBudget {
  int64_t kept, K, kRec;
};
inline IlsaBudget ilsaBudget(double prune, double recycle, int64_t visual, bool recycles = true) {
  int64_t kept = visual - ilsaFloorFrac(prune, visual);
  int64_t kRec = recycles ? ilsaFloorFrac(recycle, kept) : 0;
  return {kept, kept - kRec, kRec};
}

// The per-view strategy's split of `total` over n views holding counts[v]
// tokens (sum > 0): floor(total * counts[v] / sum) each, then the leftover
// one each to the largest remainders, ties to the lower view. `order` is n
// entries of scratch. Writes out[v].
inline void ilsaSplitBudget(int64_t total, const int64_t *counts, int64_t n, int64_t *out, int64_t *order) {
  int64_t sum = 0, given = 0;
  for (int64_t v = 0; v < n; ++v) sum += counts[v];
  if (sum <= 0) {
    for (int64_t v = 0; v < n; ++v) out[v] = 0;
    return;
  }
  for (int64_t v = 0; v < n; ++v) {
    out[v] = total * counts[v] / sum;
    given += out[v];
    order[v] = v;
  }
  std::sort(order, order + n, [&](int64_t a, int64_t b) {
    int64_t ra = total * counts[a] % sum, rb = total * counts[b] % sum;
    return ra > rb || (ra == rb && a < b);
  });
  for (int64_t i = 0; i < total - given && i < n; ++i) ++out[order[i]];
}

}  // namespace etac::rt
