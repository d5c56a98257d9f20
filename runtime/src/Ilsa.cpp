#include "etac/runtime/Ilsa.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "etac/runtime/IlsaBudget.h"
#include "etac/runtime/Parallel.h"

namespace etac::rt {

namespace {

// Hands out aligned pieces of the caller's scratch memory.
class Scratch {
 public:
  explicit Scratch(void *p) : base_(static_cast<char *>(p)) {}
  template <typename T>
  T *take(int64_t n) {
    used_ = (used_ + 15) & ~size_t(15);
    T *r = reinterpret_cast<T *>(base_ + used_);
    used_ += static_cast<size_t>(n) * sizeof(T);
    return r;
  }
  // The bytes take() would use for these requests, without memory.
  template <typename T>
  static size_t bytes(size_t &total, int64_t n) {
    total = ((total + 15) & ~size_t(15)) + static_cast<size_t>(n) * sizeof(T);
    return total;
  }

 private:
  char *base_;
  size_t used_ = 0;
};

IlsaBudget budget(const IlsaSelectParams &p) {
  return ilsaBudget(p.prune, p.recycle, p.visual, p.strategy != IlsaStrategy::TopkOnly);
}

// Softmax of x[n] in place.
void softmax(float *x, int64_t n) {
  float mx = -INFINITY, sum = 0;
  for (int64_t i = 0; i < n; ++i) mx = std::max(mx, x[i]);
  for (int64_t i = 0; i < n; ++i) sum += (x[i] = std::exp(x[i] - mx));
  for (int64_t i = 0; i < n; ++i) x[i] /= sum;
}

// Sixteen independent partial sums, which the compiler keeps in vector
// registers without reassociating anything itself; then summed in a fixed
// order. (Where the compiler contracts a*b+c into an FMA, as -march with
// GCC's default -ffp-contract=fast does, the products round differently.)
float dot(const float *a, const float *b, int64_t n) {
  constexpr int kLanes = 16;
  float acc[kLanes] = {};
  int64_t i = 0;
  for (; i + kLanes <= n; i += kLanes)
    for (int l = 0; l < kLanes; ++l) acc[l] += a[i + l] * b[i + l];
  float s = 0;
  for (; i < n; ++i) s += a[i] * b[i];
  for (int l = 0; l < kLanes; ++l) s += acc[l];
  return s;
}

// The tasks ILSA's scoring steps split their rows into: fixed, so that the
// partial sums, combined in task order, do not depend on the thread count.
constexpr int kTasks = 16;

// Sorts idx[0..n) by value descending, ties to the lower index first (the
// reference's stable sort of -value), and returns min(k, n).
int64_t topk(int64_t *idx, int64_t n, int64_t k, const float *value) {
  std::sort(idx, idx + n,
            [&](int64_t a, int64_t b) { return value[a] > value[b] || (value[a] == value[b] && a < b); });
  return std::min(k, n);
}

// Appends to `out` the top-K of members by s, then the top-kRec by d among
// the rest; `work` and `taken` are scratch of the members' size and of V.
int64_t scoreAndRecycle(const float *s, const float *d, const int64_t *members, int64_t n, int64_t K,
                        int64_t kRec, int64_t *work, unsigned char *taken, int64_t *out) {
  std::copy(members, members + n, work);
  int64_t top = topk(work, n, K, s), count = 0;
  for (int64_t i = 0; i < top; ++i) taken[work[i]] = 1, out[count++] = work[i];
  int64_t rest = 0;
  for (int64_t i = 0; i < n; ++i)
    if (!taken[members[i]]) work[rest++] = members[i];
  int64_t rec = topk(work, rest, kRec, d);
  for (int64_t i = 0; i < rec; ++i) out[count++] = work[i];
  for (int64_t i = 0; i < count; ++i) taken[out[i]] = 0;
  return count;
}

}  // namespace

bool IlsaLayout::resolve(int64_t L, char *err, size_t errLen) {
  int64_t capacity = 0;
  for (int i = 0; i < count; ++i) capacity += segments[3 * i + 1];
  end = L - (visual < 0 ? capacity : visual) + capacity;
  for (int i = 0, last = 0; i < count; ++i) {
    const int64_t *s = segments + 3 * i;
    int64_t offset = s[0] < 0 ? end + s[0] : s[0];
    if (offset < last || s[1] < 1 || offset + s[1] > end) {
      if (err)
        std::snprintf(
            err, errLen,
            "ILSA: visual segment %d (offset %lld, length %lld) lies outside the %lld positions of the "
            "original sequence or overlaps the one before",
            i, static_cast<long long>(s[0]), static_cast<long long>(s[1]), static_cast<long long>(end));
      return false;
    }
    last = static_cast<int>(offset + s[1]);
  }
  return true;
}

bool IlsaLayout::countsVisual() const {
  bool endRelative = false;
  for (int i = 0; i < count; ++i) endRelative |= segments[3 * i] < 0;
  return visual >= 0 || endRelative;
}

int64_t IlsaLayout::viewOf(int64_t position) const {
  for (int i = 0; i < count; ++i) {
    const int64_t *s = segments + 3 * i;
    int64_t offset = s[0] < 0 ? end + s[0] : s[0];
    if (position >= offset && position < offset + s[1]) return s[2];
  }
  return -1;
}

int64_t IlsaLayout::views() const {
  int64_t n = 0;
  for (int i = 0; i < count; ++i) n = std::max(n, segments[3 * i + 2] + 1);
  return n;
}

namespace {
// The layout resolved for L positions, with its visual count checked
// against `positions` where it matters (IlsaLayout::countsVisual).
bool resolved(const IlsaLayout &layout, int64_t L, const int64_t *positions, IlsaLayout &out, char *err,
              size_t errLen) {
  out = layout;
  if (!out.resolve(L, err, errLen)) return false;
  if (!out.countsVisual()) return true;
  int64_t n = 0, expected = out.visual;
  if (expected < 0) {  // all of the segments' positions
    expected = 0;
    for (int i = 0; i < out.count; ++i) expected += out.segments[3 * i + 1];
  }
  for (int64_t i = 0; i < L; ++i) n += out.viewOf(positions[i]) >= 0;
  if (n != expected && err)
    std::snprintf(err, errLen, "ILSA: the positions hold %lld visual tokens, the model was compiled for %lld",
                  static_cast<long long>(n), static_cast<long long>(expected));
  return n == expected;
}
}  // namespace

size_t ilsaAnchorsScratchBytes(int64_t L) {
  size_t t = 0;
  Scratch::bytes<float>(t, kTasks * L);  // one softmax row per task
  Scratch::bytes<float>(t, kTasks * L);  // one partial sum over rows per task
  return Scratch::bytes<int64_t>(t, L);
}

bool ilsaAnchors(const float *h, int64_t L, int64_t D, const int64_t *positions, const IlsaLayout &given,
                 void *scratch, bool *anchors) {
  IlsaLayout layout;
  if (!resolved(given, L, positions, layout, nullptr, 0)) return false;
  Scratch mem(scratch);
  float *rows = mem.take<float>(kTasks * L), *partial = mem.take<float>(kTasks * L);
  int64_t *text = mem.take<int64_t>(L), T = 0, V = 0;
  for (int64_t i = 0; i < L; ++i) {
    anchors[i] = false;
    if (layout.viewOf(positions[i]) < 0)
      text[T++] = i;
    else
      ++V;
  }
  // S = softmax(H_V H_T^T) over the text axis, summed over the visual rows:
  // task i takes rows i, i + kTasks, ...
  auto task = [&](int i) {
    float *row = rows + i * L, *m = partial + i * L;
    std::fill(m, m + T, 0.0f);
    for (int64_t v = i; v < L && T > 0; v += kTasks) {
      if (layout.viewOf(positions[v]) < 0) continue;
      for (int64_t t = 0; t < T; ++t) row[t] = dot(h + v * D, h + text[t] * D, D);
      softmax(row, T);
      for (int64_t t = 0; t < T; ++t) m[t] += row[t];
    }
  };
  parallelFor(kTasks, task);
  float *m = partial, tau = 0;
  for (int i = 1; i < kTasks; ++i)
    for (int64_t t = 0; t < T; ++t) m[t] += partial[i * L + t];
  for (int64_t t = 0; t < T; ++t) tau += (m[t] /= static_cast<float>(std::max<int64_t>(V, 1)));
  tau /= static_cast<float>(std::max<int64_t>(T, 1));
  bool any = false;
  for (int64_t t = 0; t < T && V > 0; ++t) any |= (anchors[text[t]] = m[t] > tau);
  if (!any)
    for (int64_t t = 0; t < T; ++t) anchors[text[t]] = true;
  return true;
}

size_t ilsaScoreScratchBytes(int64_t L, int64_t heads) {
  size_t t = 0;
  Scratch::bytes<float>(t, heads * L);         // one softmax row per head
  return Scratch::bytes<float>(t, heads * L);  // one partial score per head
}

bool ilsaScore(const float *q, const float *k, const bool *anchors, int64_t L, int64_t heads, int64_t kvHeads,
               int64_t headDim, float scale, void *scratch, float *score) {
  Scratch mem(scratch);
  float *rows = mem.take<float>(heads * L), *partial = mem.take<float>(heads * L);
  int64_t E = heads * headDim, Ek = kvHeads * headDim, group = heads / kvHeads, A = 0;
  for (int64_t a = 0; a < L; ++a) A += anchors[a];
  if (A == 0) return false;
  // One task per head, over the anchor rows (only those are computed).
  auto task = [&](int hd) {
    float *row = rows + hd * L, *s = partial + hd * L;
    std::fill(s, s + L, 0.0f);
    for (int64_t a = 0; a < L; ++a) {
      if (!anchors[a]) continue;
      for (int64_t j = 0; j < L; ++j)
        row[j] = scale * dot(q + a * E + hd * headDim, k + j * Ek + hd / group * headDim, headDim);
      softmax(row, L);
      for (int64_t j = 0; j < L; ++j) s[j] += row[j];
    }
  };
  parallelFor(static_cast<int>(heads), task);
  std::fill(score, score + L, 0.0f);
  for (int64_t hd = 0; hd < heads; ++hd)
    for (int64_t j = 0; j < L; ++j) score[j] += partial[hd * L + j];
  for (int64_t j = 0; j < L; ++j) score[j] /= static_cast<float>(heads * A);
  return true;
}

size_t ilsaProbeScoreScratchBytes(int64_t L, int64_t headDim) {
  size_t t = 0;
  Scratch::bytes<float>(t, L);
  Scratch::bytes<float>(t, headDim);
  return Scratch::bytes<float>(t, headDim);
}

namespace {
// Rotate-half RoPE of x[d] at `pos`: freqs = float(pos) * invFreq on both halves.
void rope(const float *x, int64_t d, int64_t pos, const float *invFreq, float *y) {
  int64_t half = d / 2;
  for (int64_t i = 0; i < d; ++i) {
    float f = static_cast<float>(pos) * invFreq[i % half];
    float rotated = i < half ? -x[i + half] : x[i - half];
    y[i] = x[i] * std::cos(f) + rotated * std::sin(f);
  }
}
}  // namespace

bool ilsaProbeScore(const float *q, const float *k, const int64_t *positions, const float *invFreq, int64_t L,
                    int64_t heads, int64_t headDim, float scale, const IlsaLayout &given, void *scratch,
                    float *score) {
  IlsaLayout layout;
  if (!resolved(given, L, positions, layout, nullptr, 0)) return false;
  Scratch mem(scratch);
  float *row = mem.take<float>(L), *qr = mem.take<float>(headDim), *kr = mem.take<float>(headDim);
  int64_t p = -1, E = heads * headDim;
  for (int64_t i = 0; i < L; ++i)
    if (layout.viewOf(positions[i]) < 0) p = i;
  if (p < 0) return false;
  std::fill(score, score + L, 0.0f);
  for (int64_t hd = 0; hd < heads; ++hd) {
    rope(q + p * E + hd * headDim, headDim, positions[p], invFreq, qr);
    float mx = -INFINITY, sum = 0;
    for (int64_t j = 0; j < L; ++j) {
      if (positions[j] > positions[p]) continue;  // causal by original position
      rope(k + j * E + hd * headDim, headDim, positions[j], invFreq, kr);
      row[j] = scale * dot(qr, kr, headDim);
      mx = std::max(mx, row[j]);
    }
    for (int64_t j = 0; j < L; ++j)
      sum += (row[j] = positions[j] > positions[p] ? 0.0f : std::exp(row[j] - mx));
    for (int64_t j = 0; j < L; ++j) score[j] += row[j] / sum;
  }
  for (int64_t j = 0; j < L; ++j) score[j] /= static_cast<float>(heads);
  return true;
}

int64_t ilsaKeptLength(int64_t L, const IlsaSelectParams &p) {
  return L - p.visual + budget(p).kept;
}

size_t ilsaSelectScratchBytes(int64_t L, int64_t D, const IlsaSelectParams &p) {
  int64_t V = p.visual, views = p.layout.views();
  size_t t = 0;
  Scratch::bytes<int64_t>(t, V);        // vis
  Scratch::bytes<int64_t>(t, V);        // view of each visual token
  Scratch::bytes<float>(t, V);          // s
  Scratch::bytes<float>(t, V);          // d
  Scratch::bytes<int64_t>(t, V);        // work
  Scratch::bytes<int64_t>(t, V);        // members
  Scratch::bytes<int64_t>(t, V);        // chosen
  Scratch::bytes<unsigned char>(t, V);  // taken
  Scratch::bytes<float>(t, D);          // one normalised row
  Scratch::bytes<float>(t, views * D);  // per-view sums of normalised rows
  Scratch::bytes<int64_t>(t, views);    // tokens per view
  Scratch::bytes<int64_t>(t, views);    // budget per view
  Scratch::bytes<int64_t>(t, views);    // views by remainder
  Scratch::bytes<float>(t, V);          // norms
  (void)L;
  return t;
}

bool ilsaSelect(const float *score, const float *h, const int64_t *positions, int64_t L, int64_t D,
                const IlsaSelectParams &given, void *scratch, int64_t *kept, char *err, size_t errLen) {
  IlsaSelectParams p = given;
  p.layout.visual = p.visual;
  if (!p.layout.resolve(L, err, errLen)) return false;
  Scratch mem(scratch);
  int64_t V = p.visual, views = p.layout.views();
  int64_t *vis = mem.take<int64_t>(V), *visView = mem.take<int64_t>(V);
  float *s = mem.take<float>(V), *d = mem.take<float>(V);
  int64_t *work = mem.take<int64_t>(V), *members = mem.take<int64_t>(V), *chosen = mem.take<int64_t>(V);
  unsigned char *taken = mem.take<unsigned char>(V);
  float *hn = mem.take<float>(D), *sums = mem.take<float>(views * D);
  int64_t *perView = mem.take<int64_t>(views), *viewBudget = mem.take<int64_t>(views),
          *byRem = mem.take<int64_t>(views);
  float *norm = mem.take<float>(V);

  int64_t n = 0, out = 0;
  for (int64_t i = 0; i < L; ++i) {
    int64_t v = p.layout.viewOf(positions[i]);
    if (v < 0) continue;
    if (n == V) break;
    vis[n] = i, visView[n] = v, ++n;
  }
  n = 0;
  for (int64_t i = 0; i < L; ++i) n += p.layout.viewOf(positions[i]) >= 0;
  if (n != V) {
    std::snprintf(err, errLen, "ILSA: the positions hold %lld visual tokens, the model was compiled for %lld",
                  static_cast<long long>(n), static_cast<long long>(V));
    return false;
  }
  IlsaBudget b = budget(p);
  int64_t nChosen = 0;
  std::fill(taken, taken + V, 0);
  if (score)
    for (int64_t i = 0; i < V; ++i) s[i] = score[vis[i]];
  for (int64_t i = 0; i < V; ++i) work[i] = i;

  if (b.kept == V) {
    for (int64_t i = 0; i < V; ++i) chosen[nChosen++] = i;
  } else if (p.strategy == IlsaStrategy::Random) {
    // torch 1.13's CPU randperm(V, manual_seed(seed)): mt19937, Fisher-Yates.
    std::mt19937 gen(static_cast<uint32_t>(static_cast<uint64_t>(p.seed)));
    for (int64_t i = 0; i + 1 < V; ++i) std::swap(work[i], work[i + static_cast<int64_t>(gen() % (V - i))]);
    for (int64_t i = 0; i < b.kept; ++i) chosen[nChosen++] = work[i];
  } else if (p.strategy == IlsaStrategy::FastV) {
    int64_t k = topk(work, V, b.kept, s);
    for (int64_t i = 0; i < k; ++i) chosen[nChosen++] = work[i];
  } else {
    // Diversity in O(V D): sum_j cos(h_i, h_j) over i's view = hn_i . S_view - hn_i . hn_i.
    std::fill(sums, sums + views * D, 0.0f);
    std::fill(perView, perView + views, 0);
    for (int64_t i = 0; i < V; ++i) {
      const float *x = h + vis[i] * D;
      norm[i] = std::max(std::sqrt(dot(x, x, D)), 1e-12f);
      for (int64_t c = 0; c < D; ++c) sums[visView[i] * D + c] += x[c] / norm[i];
      ++perView[visView[i]];
    }
    for (int64_t i = 0; i < V; ++i) {
      const float *x = h + vis[i] * D;
      for (int64_t c = 0; c < D; ++c) hn[c] = x[c] / norm[i];
      int64_t count = perView[visView[i]];
      d[i] = count == 1 ? 1.0f
                        : 1.0f - (dot(hn, sums + visView[i] * D, D) - dot(hn, hn, D)) /
                                     static_cast<float>(count - 1);
    }
    if (p.strategy == IlsaStrategy::PerView) {
      // Largest-remainder split of `kept` over the views, then per view.
      ilsaSplitBudget(b.kept, perView, views, viewBudget, byRem);
      for (int64_t v = 0; v < views; ++v) {
        if (perView[v] == 0) continue;
        int64_t m = 0;
        for (int64_t i = 0; i < V; ++i)
          if (visView[i] == v) members[m++] = i;
        int64_t r = ilsaFloorFrac(p.recycle, viewBudget[v]);
        nChosen += scoreAndRecycle(s, d, members, m, viewBudget[v] - r, r, work, taken, chosen + nChosen);
      }
    } else {
      for (int64_t i = 0; i < V; ++i) members[i] = i;
      nChosen = scoreAndRecycle(s, d, members, V, b.K, b.kRec, work, taken, chosen);
    }
  }
  // Kept = the text positions and the chosen visual ones, ascending.
  for (int64_t i = 0; i < nChosen; ++i) taken[chosen[i]] = 1;
  for (int64_t i = 0, j = 0; i < L; ++i) {
    bool visual = j < V && vis[j] == i;
    if (!visual)
      kept[out++] = i;
    else if (taken[j++])
      kept[out++] = i;
  }
  return true;
}

}  // namespace etac::rt
