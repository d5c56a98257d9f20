// Evaluator kernels of the ILSA ops (ir/lib/ops/Ilsa.cpp), written from the
// reference (models/README.md "ILSA reference", models/eta_vla.py). All
// scoring is float32, as in the reference; the matrix products go through
// Eigen. Shapes and attributes are checked by the type functions
// (resultShapes); what only the data can tell (how many visual tokens the
// positions hold, a last text position to probe) is checked here.
#include "etac/ir/Ilsa.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "EvalUtil.h"
#include "etac/eval/Evaluator.h"
#include "etac/ir/OpRegistry.h"

namespace etac {

namespace eval {

namespace {

using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using ConstMap = Eigen::Map<const RowMatrix>;
using Index = std::vector<int64_t>;

// The view of every current position (-1: text), from its original position
// id. End-relative segments resolve against the original length L0 = L -
// visual + capacity (etac/ir/Ilsa.h), from the op's `visual`; a segment
// outside [0, L0) is an error, and so is a count of visual positions other
// than `visual` (the wiring that L0 relies on).
Index viewsOf(const Op &op, const Tensor &positions) {
  std::vector<IlsaSegment> segs = parseVisualSegments(op.getInts("visual_segments"));
  int64_t L = positions.numel(), visual = op.getInt("visual", ilsaCapacity(segs));
  bool endRelative = ilsaEndRelative(segs);
  segs = resolveVisualSegments(segs, ilsaOriginalLength(segs, L, visual));
  Index views;
  int64_t n = 0;
  for (int64_t i = 0; i < L; ++i) {
    views.push_back(ilsaViewOf(segs, positions.data<int64_t>()[i]));
    n += views.back() >= 0;
  }
  check(n == visual || (!op.hasAttr("visual") && !endRelative), "positions hold ", n,
        " visual tokens but the op was built for visual = ", visual);
  return views;
}

// The positions whose view is (or is not) text, in sequence order.
Index where(const Index &views, bool text) {
  Index r;
  for (size_t i = 0; i < views.size(); ++i)
    if ((views[i] < 0) == text) r.push_back(static_cast<int64_t>(i));
  return r;
}

// Rows `rows` of a row-major [n, cols] matrix, columns [col, col + width).
RowMatrix gatherRows(const float *m, int64_t cols, const Index &rows, int64_t col, int64_t width) {
  RowMatrix r(static_cast<int64_t>(rows.size()), width);
  for (size_t i = 0; i < rows.size(); ++i)
    for (int64_t j = 0; j < width; ++j) r(static_cast<int64_t>(i), j) = m[rows[i] * cols + col + j];
  return r;
}

// Softmax of each row, in place.
void softmaxRows(RowMatrix &s) {
  for (int64_t r = 0; r < s.rows(); ++r) {
    float mx = s.row(r).maxCoeff();
    s.row(r) = (s.row(r).array() - mx).exp();
    s.row(r) /= s.row(r).sum();
  }
}

EvalResults anchorsKernel(const Op &op, const Args &in) {
  const Tensor &h = *in[0];
  resultShapes(op, in);
  int64_t D = h.dim(2);
  Index views = viewsOf(op, *in[1]), vis = where(views, false), txt = where(views, true);
  Tensor out(DType::Bool, {h.dim(1)});
  bool *a = out.data<bool>();
  if (vis.empty()) {  // no visual rows to average: every text position (the reference's fallback)
    for (int64_t t : txt) a[t] = true;
    return {out};
  }
  if (txt.empty()) return {out};
  RowMatrix hv = gatherRows(h.data<float>(), D, vis, 0, D), ht = gatherRows(h.data<float>(), D, txt, 0, D);
  RowMatrix s = hv * ht.transpose();  // [visual, text], no scaling
  softmaxRows(s);
  Eigen::RowVectorXf m = s.colwise().sum() / static_cast<float>(vis.size());
  float tau = m.mean();
  bool any = false;
  for (size_t t = 0; t < txt.size(); ++t) {
    a[txt[t]] = m(static_cast<int64_t>(t)) > tau;  // strictly above the mean
    any = any || a[txt[t]];
  }
  if (!any)
    for (int64_t t : txt) a[t] = true;
  return {out};
}

EvalResults scoreKernel(const Op &op, const Args &in) {
  const Tensor &q = *in[0], &k = *in[1], &anchors = *in[2];
  resultShapes(op, in);
  int64_t L = q.dim(1), E = q.dim(2), H = op.getInt("heads"), d = E / H;
  // Grouped-query attention: query head h scores against k head h / group.
  int64_t G = op.getInt("kv_heads", H), group = H / G, Ek = k.dim(2);
  float scale = static_cast<float>(op.getFloat("scale", 0.0));
  Index rows;
  for (int64_t i = 0; i < L; ++i)
    if (anchors.data<bool>()[i]) rows.push_back(i);
  check(!rows.empty(), "no anchor positions (ILSAAnchors always gives at least one when there is text)");
  Eigen::RowVectorXf s = Eigen::RowVectorXf::Zero(L);
  Index all(L);
  for (int64_t i = 0; i < L; ++i) all[i] = i;
  for (int64_t head = 0; head < H; ++head) {
    // Only the anchor rows of the attention matrix are computed.
    RowMatrix qa = gatherRows(q.data<float>(), E, rows, head * d, d);
    RowMatrix kh = gatherRows(k.data<float>(), Ek, all, head / group * d, d);
    RowMatrix a = scale * (qa * kh.transpose());
    softmaxRows(a);
    s += a.colwise().sum();
  }
  s /= static_cast<float>(H * static_cast<int64_t>(rows.size()));
  Tensor out(DType::F32, {L});
  std::copy(s.data(), s.data() + L, out.data<float>());
  return {out};
}

// Rotate-half RoPE of one head vector x[d] at position `pos`, as
// models/eta_vla.py does: freqs = float(pos) * inv_freq over both halves.
void rope(const float *x, int64_t d, int64_t pos, const float *invFreq, float *y) {
  int64_t half = d / 2;
  for (int64_t i = 0; i < d; ++i) {
    float f = static_cast<float>(pos) * invFreq[i % half];
    float rotated = i < half ? -x[i + half] : x[i - half];
    y[i] = x[i] * std::cos(f) + rotated * std::sin(f);
  }
}

EvalResults probeScoreKernel(const Op &op, const Args &in) {
  const Tensor &q = *in[0], &k = *in[1], &positions = *in[2], &invFreq = *in[3];
  resultShapes(op, in);
  int64_t L = q.dim(1), E = q.dim(2), H = op.getInt("heads"), d = E / H;
  float scale = static_cast<float>(op.getFloat("scale", 0.0));
  Index txt = where(viewsOf(op, positions), true);
  check(!txt.empty(), "no text position to probe (every position id lies in visual_segments)");
  int64_t p = txt.back();
  const int64_t *pos = positions.data<int64_t>();
  std::vector<float> qr(d), kr(d), logits(L);
  Tensor out(DType::F32, {L});
  float *s = out.data<float>();
  for (int64_t head = 0; head < H; ++head) {
    rope(q.data<float>() + p * E + head * d, d, pos[p], invFreq.data<float>(), qr.data());
    float mx = -INFINITY;
    for (int64_t j = 0; j < L; ++j) {
      if (pos[j] > pos[p]) continue;  // causal by original position: later keys are masked
      rope(k.data<float>() + j * E + head * d, d, pos[j], invFreq.data<float>(), kr.data());
      float dot = 0;
      for (int64_t i = 0; i < d; ++i) dot += qr[i] * kr[i];
      logits[j] = scale * dot;
      mx = std::max(mx, logits[j]);
    }
    float sum = 0;
    for (int64_t j = 0; j < L; ++j) {
      logits[j] = pos[j] > pos[p] ? 0.0f : std::exp(logits[j] - mx);
      sum += logits[j];
    }
    for (int64_t j = 0; j < L; ++j) s[j] += logits[j] / sum;
  }
  for (int64_t j = 0; j < L; ++j) s[j] /= static_cast<float>(H);
  return {out};
}

// The first k of `idx` (positions into `v`) ordered by v descending, ties to
// the lower position first: torch.sort(-v, stable=True), the reference's tie rule.
Index stableTopk(const std::vector<float> &v, Index idx, int64_t k) {
  std::stable_sort(idx.begin(), idx.end(), [&](int64_t a, int64_t b) { return v[a] > v[b]; });
  idx.resize(static_cast<size_t>(std::min<int64_t>(k, static_cast<int64_t>(idx.size()))));
  return idx;
}

// Top-K of `members` by s, then the top-kRec by d among the rest.
Index scoreAndRecycle(const std::vector<float> &s, const std::vector<float> &d, const Index &members,
                      int64_t K, int64_t kRec) {
  Index top = stableTopk(s, members, K), rest;
  std::vector<bool> taken(s.size(), false);
  for (int64_t i : top) taken[i] = true;
  for (int64_t i : members)
    if (!taken[i]) rest.push_back(i);
  for (int64_t i : stableTopk(d, rest, kRec)) top.push_back(i);
  return top;
}

// d_i = 1 - (1/(N_v-1)) sum_{j != i, same view} cos(h_i, h_j), 1 if N_v = 1;
// in O(N*D) per view: the sum is hn_i . (sum of hn over the view) - hn_i . hn_i.
std::vector<float> diversity(const Tensor &h, const Index &vis, const Index &views) {
  int64_t D = h.dim(2), n = static_cast<int64_t>(vis.size());
  RowMatrix hn = gatherRows(h.data<float>(), D, vis, 0, D);
  for (int64_t i = 0; i < n; ++i) hn.row(i) /= std::max(hn.row(i).norm(), 1e-12f);
  std::vector<float> d(n);
  std::vector<int64_t> viewIds(views);
  std::sort(viewIds.begin(), viewIds.end());
  viewIds.erase(std::unique(viewIds.begin(), viewIds.end()), viewIds.end());
  for (int64_t v : viewIds) {
    Eigen::RowVectorXf sum = Eigen::RowVectorXf::Zero(D);
    int64_t count = 0;
    for (int64_t i = 0; i < n; ++i)
      if (views[i] == v) sum += hn.row(i), ++count;
    for (int64_t i = 0; i < n; ++i)
      if (views[i] == v)
        d[i] = count == 1
                   ? 1.0f
                   : 1.0f - (hn.row(i).dot(sum) - hn.row(i).squaredNorm()) / static_cast<float>(count - 1);
  }
  return d;
}

// torch 1.13's CPU torch.randperm(n, generator=torch.Generator().manual_seed(seed)):
// mt19937 seeded with the low 32 bits of the seed, then Fisher-Yates drawing
// one 32-bit output per step (checked against torch for n up to 70000).
Index randperm(int64_t n, int64_t seed) {
  std::mt19937 gen(static_cast<uint32_t>(static_cast<uint64_t>(seed)));
  Index r(n);
  for (int64_t i = 0; i < n; ++i) r[i] = i;
  for (int64_t i = 0; i + 1 < n; ++i) std::swap(r[i], r[i + static_cast<int64_t>(gen() % (n - i))]);
  return r;
}

EvalResults selectKernel(const Op &op, const Args &in) {
  const Tensor *score = in[0];
  const Tensor &h = *in[1], &positions = *in[2];
  int64_t outLen = resultShapes(op, in)[0][0];
  Index views = viewsOf(op, positions), vis = where(views, false), txt = where(views, true);
  int64_t V = op.getInt("visual"), n = static_cast<int64_t>(vis.size());
  std::string strategy = op.getString("strategy", "");
  double recycle = attrFloat(op, "recycle");
  IlsaBudget b = ilsaBudget(attrFloat(op, "prune"), recycle, V, strategy != "topk-only");

  // Visual token scores, indexed like `vis`.
  std::vector<float> s;
  if (score) {
    for (int64_t i : vis) {
      float x = score->data<float>()[i];
      check(!std::isnan(x), "score is NaN at position ", i);
      s.push_back(x);
    }
  }
  Index all(n), chosen;  // positions into vis
  for (int64_t i = 0; i < n; ++i) all[i] = i;
  if (b.kept == n) {
    chosen = all;
  } else if (strategy == "random") {
    chosen = randperm(n, op.getInt("seed", 0));
    chosen.resize(b.kept);
  } else if (strategy == "fastv") {
    chosen = stableTopk(s, all, b.kept);
  } else {
    Index visViews;
    for (int64_t i : vis) visViews.push_back(views[i]);
    std::vector<float> d = diversity(h, vis, visViews);
    if (strategy == "per-view") {
      Index present(visViews);
      std::sort(present.begin(), present.end());
      present.erase(std::unique(present.begin(), present.end()), present.end());
      std::vector<Index> members(present.size());
      std::vector<int64_t> counts;
      for (size_t v = 0; v < present.size(); ++v) {
        for (int64_t i = 0; i < n; ++i)
          if (visViews[i] == present[v]) members[v].push_back(i);
        counts.push_back(static_cast<int64_t>(members[v].size()));
      }
      std::vector<int64_t> budgets = ilsaSplitBudget(b.kept, counts);
      for (size_t v = 0; v < present.size(); ++v) {
        int64_t r = ilsaFloorFrac(recycle, budgets[v]);  // recycling per view
        for (int64_t i : scoreAndRecycle(s, d, members[v], budgets[v] - r, r)) chosen.push_back(i);
      }
    } else {  // ilsa, topk-only
      chosen = scoreAndRecycle(s, d, all, b.K, b.kRec);
    }
  }

  Index keep = txt;
  for (int64_t i : chosen) keep.push_back(vis[i]);
  std::sort(keep.begin(), keep.end());
  check(static_cast<int64_t>(keep.size()) == outLen, "internal: ILSASelect kept ", keep.size(),
        " positions, its type says ", outLen);
  return {Tensor::fromVector<int64_t>(DType::I64, {outLen}, keep)};
}

}  // namespace

}  // namespace eval

namespace eval {
namespace {

// The fused op's reference is the composition of the two ops it fuses.
}  // namespace
}  // namespace eval

void registerIlsaKernels(EvalKernelRegistry &r) {
  using namespace eval;
  r.add("ILSAAnchors", anchorsKernel);
  r.add("ILSAScore", scoreKernel);
  r.add("ILSAProbeScore", probeScoreKernel);
  r.add("ILSASelect", selectKernel);
}

}  // namespace etac
