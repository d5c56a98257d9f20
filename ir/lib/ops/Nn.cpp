// Neural-network op definitions (ONNX opset 13-17 semantics): MatMul, Gemm,
// Conv, the pools, Softmax/LogSoftmax/Hardmax, the normalizations and Einsum.
#include <algorithm>
#include <cctype>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "OpUtil.h"
#include "etac/ir/Error.h"

namespace etac {

using Dims = std::vector<Dim>;

namespace ops {

// Defined in Tensor.cpp: two dims that must be equal, as one; broadcasting
// of two shapes.

namespace {

// ceil(d / s), as an affine dim when d divides exactly.
Dim ceilDiv(const Dim &d, int64_t s) {
  if (d.isConstant()) return (d.value() + s - 1) / s;
  return d.divExact(s);
}

// Windows of stride s that start within `room` + 1 positions: floor(room/s)+1
// (or ceil, in ceil mode).
Dim windowCount(const Dim &room, int64_t s, bool ceilMode) {
  if (!room.isConstant()) return room.divExact(s) + Dim(1);
  int64_t r = room.value();
  return (ceilMode ? (r + s - 1) / s : r / s) + 1;
}

}  // namespace

// Sliding-window geometry of Conv and the pools (strides, dilations, pads,
// auto_pad, ceil_mode): the output spatial dims for input spatial dims `in`
// and, when `pads` is given, the pads [begin..., end...] actually applied
// (auto_pad SAME_* derives them from the input size, so they are exact only
// for constant dims). Also used by the kernels.
Dims windowOutputDims(const Op &op, const Dims &in, const std::vector<int64_t> &kernel,
                      std::vector<int64_t> *pads) {
  auto bad = [&](const std::string &msg) { fail(op.describe(), ": ", msg); };
  size_t n = in.size();
  auto ints = [&](const char *name, int64_t dflt, size_t count, int64_t min) {
    std::vector<int64_t> v = op.getInts(name, std::vector<int64_t>(count, dflt));
    if (v.size() != count)
      bad(std::string(name) + " has " + std::to_string(v.size()) + " values, expected " +
          std::to_string(count));
    for (int64_t x : v)
      if (x < min) bad(std::string(name) + " has invalid value " + std::to_string(x));
    return v;
  };
  if (kernel.size() != n)
    bad("kernel_shape has " + std::to_string(kernel.size()) + " values for " + std::to_string(n) +
        " spatial dims");
  for (int64_t k : kernel)
    if (k < 1) bad("invalid kernel size " + std::to_string(k));
  std::vector<int64_t> strides = ints("strides", 1, n, 1), dil = ints("dilations", 1, n, 1);
  std::vector<int64_t> explicitPads = ints("pads", 0, 2 * n, 0);
  std::string autoPad = op.getString("auto_pad", "NOTSET");
  bool same = autoPad == "SAME_UPPER" || autoPad == "SAME_LOWER";
  if (!same && autoPad != "NOTSET" && autoPad != "VALID") bad("unknown auto_pad '" + autoPad + "'");
  bool ceilMode = op.getInt("ceil_mode", 0) != 0;
  if (pads) pads->assign(2 * n, 0);

  Dims out;
  for (size_t i = 0; i < n; ++i) {
    const Dim &d = in[i];
    int64_t s = strides[i], extent = dil[i] * (kernel[i] - 1) + 1;
    if (same) {
      // As many windows as strides fit; the padding needed for them is split
      // evenly, the odd one at the end (SAME_UPPER) or the start (SAME_LOWER).
      Dim o = ceilDiv(d, s);
      if (pads && d.isConstant()) {
        int64_t total = std::max<int64_t>(0, (o.value() - 1) * s + extent - d.value());
        (*pads)[i] = autoPad == "SAME_UPPER" ? total / 2 : total - total / 2;
        (*pads)[i + n] = total - (*pads)[i];
      }
      out.push_back(o);
      continue;
    }
    int64_t begin = autoPad == "VALID" ? 0 : explicitPads[i];
    int64_t end = autoPad == "VALID" ? 0 : explicitPads[i + n];
    Dim room = d + Dim(begin + end - extent);
    if (room.isConstant() && room.value() < 0)
      bad("window of extent " + std::to_string(extent) + " does not fit the padded input dim " +
          (d + Dim(begin + end)).str());
    Dim o = windowCount(room, s, ceilMode);
    // In ceil mode the last window must still start inside the input or the
    // leading padding, not in the trailing padding.
    if (ceilMode && o.isConstant() && d.isConstant() && (o.value() - 1) * s >= d.value() + begin)
      o = o.value() - 1;
    if (pads) {
      (*pads)[i] = begin;
      (*pads)[i + n] = end;
    }
    out.push_back(o);
  }
  return out;
}

// Labels of ellipsis dims: kEllipsisLabel + i for the i-th of the broadcast
// ellipsis dims, aligned to the right across operands as numpy broadcasts.
constexpr int kEllipsisLabel = 256;

// The labels of an Einsum equation for operands of the given ranks: one list
// per operand, one label per dim (letters are their character codes), then
// the output's. Also used by the kernel.
std::vector<std::vector<int>> parseEinsum(const Op &op, const std::vector<size_t> &ranks) {
  std::string eq;
  for (char ch : op.getString("equation", ""))
    if (ch != ' ') eq += ch;
  auto bad = [&](const std::string &msg) { fail(op.describe(), ": equation '", eq, "': ", msg); };

  size_t arrow = eq.find("->");
  std::string lhs = eq.substr(0, arrow);
  std::vector<std::string> terms;
  for (size_t start = 0;;) {
    size_t comma = lhs.find(',', start);
    terms.push_back(lhs.substr(start, comma - start));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  if (terms.size() != ranks.size())
    bad(std::to_string(terms.size()) + " terms for " + std::to_string(ranks.size()) + " operands");

  // Letters of a term, with -1 where its ellipsis stands.
  auto parseTerm = [&](const std::string &t) {
    std::vector<int> labels;
    for (size_t i = 0; i < t.size(); ++i) {
      if (t.compare(i, 3, "...") == 0) {
        if (std::count(labels.begin(), labels.end(), -1)) bad("more than one ellipsis in a term");
        labels.push_back(-1);
        i += 2;
      } else if (std::isalpha(static_cast<unsigned char>(t[i]))) {
        labels.push_back(t[i]);
      } else {
        bad(std::string("unexpected character '") + t[i] + "'");
      }
    }
    return labels;
  };
  auto expand = [](const std::vector<int> &labels, int64_t count, int64_t total) {
    std::vector<int> r;
    for (int l : labels) {
      if (l != -1)
        r.push_back(l);
      else
        for (int64_t i = total - count; i < total; ++i) r.push_back(kEllipsisLabel + i);
    }
    return r;
  };

  std::vector<std::vector<int>> parsed;
  std::vector<int64_t> ellipsisDims;
  int64_t total = 0;  // dims the ellipses stand for, after broadcasting
  for (size_t k = 0; k < terms.size(); ++k) {
    parsed.push_back(parseTerm(terms[k]));
    bool hasEllipsis = std::count(parsed[k].begin(), parsed[k].end(), -1) > 0;
    int64_t letters = parsed[k].size() - hasEllipsis;
    int64_t e = static_cast<int64_t>(ranks[k]) - letters;
    if (e < 0 || (!hasEllipsis && e != 0))
      bad("term '" + terms[k] + "' does not match an operand of rank " + std::to_string(ranks[k]));
    ellipsisDims.push_back(e);
    total = std::max(total, e);
  }
  std::vector<std::vector<int>> result;
  std::map<int, int> uses;
  for (size_t k = 0; k < parsed.size(); ++k) {
    result.push_back(expand(parsed[k], ellipsisDims[k], total));
    for (int l : parsed[k])
      if (l != -1) ++uses[l];
  }

  std::vector<int> out;
  if (arrow == std::string::npos) {  // implicit: ellipsis, then letters used once, sorted
    out = expand({-1}, total, total);
    for (const auto &[l, count] : uses)
      if (count == 1) out.push_back(l);
  } else {
    std::vector<int> labels = parseTerm(eq.substr(arrow + 2));
    std::set<int> seen;
    for (int l : labels) {
      if (l != -1 && !uses.count(l)) bad(std::string("output label '") + char(l) + "' is not an input label");
      if (!seen.insert(l).second) bad("repeated output label");
    }
    out = expand(labels, total, total);
  }
  result.push_back(out);
  return result;
}

}  // namespace ops

namespace {

using namespace ops;

void requireFloat(InferContext &c, size_t first = 0, size_t last = SIZE_MAX) {
  for (size_t i = first; i < std::min(last, c.numInputs()); ++i)
    if (c.has(i) && !isFloat(c.in(i).dtype))
      c.error("operand " + str(i) + " must be floating-point, got " + c.in(i).str());
}

void requireNumeric(InferContext &c) {
  for (size_t i = 0; i < c.numInputs(); ++i)
    if (c.has(i) && c.in(i).dtype == DType::Bool) c.error("operand " + str(i) + " must not be bool");
}

// Requires operand i, when present and ranked, to have a rank in [lo, hi].
void requireRank(InferContext &c, size_t i, size_t lo, size_t hi, const char *what) {
  if (!c.has(i)) return;
  const TensorType &t = c.in(i);
  if (t.ranked && (t.rank() < lo || t.rank() > hi))
    c.error(std::string(what) + " has unexpected rank: " + t.str());
}

// A per-channel operand (scale, bias, mean, ...) must be [C]; returns C as
// known from both.
Dim requireChannelVector(InferContext &c, size_t i, const Dim &channels, const char *what) {
  if (!c.has(i)) return channels;
  requireRank(c, i, 1, 1, what);
  if (!c.in(i).ranked) return channels;
  return mergeDims(channels, c.in(i).dims[0], c, std::string(what) + " size");
}

// ---- matrix products ----

void inferMatMul(InferContext &c) {
  requireSameDType(c);
  requireNumeric(c);
  const TensorType &a = c.in(0), &b = c.in(1);
  if (!a.ranked || !b.ranked) return result(c, TensorType::unranked(a.dtype));
  if (a.rank() == 0 || b.rank() == 0) c.error("operands must not be scalars");
  // 1-D operands are a row (left) or a column (right) vector, then dropped.
  Dims ad = a.dims, bd = b.dims;
  if (a.rank() == 1) ad.insert(ad.begin(), 1);
  if (b.rank() == 1) bd.push_back(1);
  mergeDims(ad.back(), bd[bd.size() - 2], c, "contracted dim of " + a.str() + " and " + b.str());
  Dims dims = broadcastShapes(Dims(ad.begin(), ad.end() - 2), Dims(bd.begin(), bd.end() - 2), c);
  if (a.rank() > 1) dims.push_back(ad[ad.size() - 2]);
  if (b.rank() > 1) dims.push_back(bd.back());
  result(c, TensorType(a.dtype, dims));
}

void inferGemm(InferContext &c) {
  requireSameDType(c);
  requireNumeric(c);
  requireRank(c, 0, 2, 2, "A");
  requireRank(c, 1, 2, 2, "B");
  requireRank(c, 2, 0, 2, "C");
  const TensorType &a = c.in(0), &b = c.in(1);
  bool ta = c.op.getInt("transA", 0) != 0, tb = c.op.getInt("transB", 0) != 0;
  Dim m, n;
  if (a.ranked && b.ranked) mergeDims(a.dims[ta ? 0 : 1], b.dims[tb ? 1 : 0], c, "contracted dim");
  if (a.ranked) m = a.dims[ta ? 1 : 0];
  if (b.ranked) n = b.dims[tb ? 0 : 1];
  if (c.has(2) && c.in(2).ranked) {  // C broadcasts to [M, N], one way
    const Dims &cd = c.in(2).dims;
    Dims target = {m, n};
    for (size_t i = 0; i < cd.size(); ++i) {
      const Dim &d = cd[i], &t = target[2 - cd.size() + i];
      if (d.isConstant() && t.isConstant() && d.value() != 1 && d != t)
        c.error("C " + c.in(2).str() + " does not broadcast to [" + m.str() + "," + n.str() + "]");
    }
  }
  result(c, TensorType(a.dtype, {m, n}));
}

// ---- convolution and pooling ----

// [N, C, spatial...] -> [N, channels, windowed spatial...].
TensorType windowedType(InferContext &c, const TensorType &x, const Dim &channels,
                        const std::vector<int64_t> &kernel) {
  Dims spatial(x.dims.begin() + 2, x.dims.end());
  Dims dims = {x.dims[0], channels};
  for (const Dim &d : windowOutputDims(c.op, spatial, kernel, nullptr)) dims.push_back(d);
  return TensorType(x.dtype, dims);
}

void inferConv(InferContext &c) {
  requireSameDType(c);
  requireFloat(c);
  const TensorType &x = c.in(0), &w = c.in(1);
  int64_t group = c.op.getInt("group", 1);
  if (group < 1) c.error("group must be positive, got " + str(group));
  if (!x.ranked || !w.ranked) {
    size_t r = x.ranked ? x.rank() : w.ranked ? w.rank() : 0;
    return result(c, r ? TensorType(x.dtype, unknownDims(r)) : TensorType::unranked(x.dtype));
  }
  if (x.rank() < 3 || w.rank() != x.rank())
    c.error("expects X [N,C,spatial...] and W [M,C/group,kernel...] of the same rank, got " + x.str() +
            " and " + w.str());
  const Dim &channels = x.dims[1], &m = w.dims[0];
  mergeDims(channels, w.dims[1] * Dim(group), c, "input channels (C vs W's dim 1 x group)");
  if (m.isConstant() && m.value() % group != 0)
    c.error("output channels " + m.str() + " do not divide into groups");
  requireChannelVector(c, 2, m, "B");
  std::vector<int64_t> kernel;
  if (c.op.hasAttr("kernel_shape")) {
    kernel = c.op.getInts("kernel_shape");
  } else {
    for (size_t i = 2; i < w.rank(); ++i) {
      if (!w.dims[i].isConstant()) {  // spatial dims unknown
        Dims dims = unknownDims(x.rank());
        dims[0] = x.dims[0];
        dims[1] = m;
        return result(c, TensorType(x.dtype, dims));
      }
      kernel.push_back(w.dims[i].value());
    }
  }
  for (size_t i = 0; i < kernel.size() && i + 2 < w.rank(); ++i)
    mergeDims(w.dims[i + 2], kernel[i], c, "kernel_shape vs W");
  result(c, windowedType(c, x, m, kernel));
}

void inferPool(InferContext &c) {
  const TensorType &x = c.in(0);
  DType dt = x.dtype;
  bool isMax = c.op.kind == "MaxPool";
  if (!isFloat(dt) && !(isMax && (dt == DType::I8 || dt == DType::U8)))
    c.error(std::string("element type ") + dtypeName(dt) + " is not supported");
  std::vector<int64_t> kernel = c.op.getInts("kernel_shape");
  TensorType y = TensorType(dt, unknownDims(kernel.size() + 2));
  if (x.ranked) {
    if (x.rank() != kernel.size() + 2)
      c.error("kernel_shape has " + str(kernel.size()) + " dims for input " + x.str());
    y = windowedType(c, x, x.dims[1], kernel);
  }
  result(c, y);
  if (c.op.outputs.size() > 1) result(c, withDType(y, DType::I64));  // MaxPool's Indices
}

void inferGlobalPool(InferContext &c) {
  requireFloat(c);
  requireRank(c, 0, 3, SIZE_MAX, "X");
  const TensorType &x = c.in(0);
  if (!x.ranked) return result(c, x);
  Dims dims(x.rank(), Dim(1));
  dims[0] = x.dims[0];
  dims[1] = x.dims[1];
  result(c, TensorType(x.dtype, dims));
}

// ---- normalizations ----

// Softmax, LogSoftmax, Hardmax: per-axis, same type.
void inferAxiswise(InferContext &c) {
  requireFloat(c);
  const TensorType &x = c.in(0);
  if (x.ranked) normAxis(c, c.op.getInt("axis", -1), x.rank());
  result(c, x);
}

void inferLayerNorm(InferContext &c) {
  requireSameDType(c);
  requireFloat(c);
  const TensorType &x = c.in(0);
  int64_t stash = c.op.getInt("stash_type", 1);
  if (stash != 1 && stash != 16) c.error("stash_type must be 1 (f32) or 16 (bf16), got " + str(stash));
  DType statType = stash == 1 ? DType::F32 : DType::BF16;
  size_t statResults = c.op.outputs.size() - 1;  // Mean, InvStdDev
  result(c, x);
  if (!x.ranked) {
    for (size_t i = 0; i < statResults; ++i) result(c, TensorType::unranked(statType));
    return;
  }
  int64_t r = x.rank(), axis = normAxis(c, c.op.getInt("axis", -1), r);
  for (size_t i = 1; i < 3; ++i)  // Scale and B broadcast to the normalized dims
    if (c.has(i) && c.in(i).ranked && static_cast<int64_t>(c.in(i).rank()) > r - axis)
      c.error("operand " + str(i) + " " + c.in(i).str() + " does not broadcast to the normalized dims");
  Dims stats(x.dims.begin(), x.dims.begin() + axis);
  stats.resize(r, Dim(1));
  for (size_t i = 0; i < statResults; ++i) result(c, TensorType(statType, stats));
}

void inferBatchNorm(InferContext &c) {
  requireFloat(c);
  const TensorType &x = c.in(0);
  requireRank(c, 0, 2, SIZE_MAX, "X");
  bool training = c.op.getInt("training_mode", 0) != 0;
  size_t results = c.op.outputs.size();
  if (results != 1 && !(training && results == 3))
    c.error(training ? "training mode has 1 or 3 results" : "inference mode has 1 result");
  Dim channels = x.ranked ? x.dims[1] : Dim::unknown();
  const char *names[] = {"X", "scale", "B", "input_mean", "input_var"};
  for (size_t i = 1; i < 5; ++i) channels = requireChannelVector(c, i, channels, names[i]);
  result(c, x);
  for (size_t i = 1; i < results; ++i) result(c, TensorType(c.in(3).dtype, {channels}));
}

void inferInstanceNorm(InferContext &c) {
  requireSameDType(c);
  requireFloat(c);
  requireRank(c, 0, 3, SIZE_MAX, "input");
  const TensorType &x = c.in(0);
  Dim channels = x.ranked ? x.dims[1] : Dim::unknown();
  requireChannelVector(c, 1, channels, "scale");
  requireChannelVector(c, 2, channels, "B");
  result(c, x);
}

void inferMeanVarianceNorm(InferContext &c) {
  requireFloat(c);
  const TensorType &x = c.in(0);
  if (x.ranked) {
    std::set<int64_t> seen;
    for (int64_t a : c.op.getInts("axes", {0, 2, 3}))
      if (!seen.insert(normAxis(c, a, x.rank())).second) c.error("axis " + str(a) + " is repeated");
  }
  result(c, x);
}

// ---- Einsum ----

void inferEinsum(InferContext &c) {
  requireSameDType(c);
  requireNumeric(c);
  std::vector<size_t> ranks;
  for (size_t i = 0; i < c.numInputs(); ++i) {
    if (!c.in(i).ranked) return result(c, TensorType::unranked(c.in(0).dtype));
    ranks.push_back(c.in(i).rank());
  }
  std::vector<std::vector<int>> terms = parseEinsum(c.op, ranks);
  std::map<int, Dim> size;
  for (size_t k = 0; k + 1 < terms.size(); ++k)
    for (size_t j = 0; j < terms[k].size(); ++j) {
      int l = terms[k][j];
      const Dim &d = c.in(k).dims[j];
      if (!size.count(l))
        size[l] = d;
      else if (l >= kEllipsisLabel)
        size[l] = broadcastDim(size[l], d, c);
      else
        size[l] = mergeDims(size[l], d, c, std::string("dim of label '") + char(l) + "'");
    }
  Dims dims;
  for (int l : terms.back()) dims.push_back(size.count(l) ? size[l] : Dim(1));
  result(c, TensorType(c.in(0).dtype, dims));
}

AttrSpec intAttr(const char *n) {
  return {n, AttrKind::Int};
}
AttrSpec floatAttr(const char *n) {
  return {n, AttrKind::Float};
}
AttrSpec intsAttr(const char *n) {
  return {n, AttrKind::Ints};
}
AttrSpec stringAttr(const char *n) {
  return {n, AttrKind::String};
}

}  // namespace

void registerNnOps(OpRegistry &r) {
  r.add({"MatMul", 2, 2, 1, 1, {}, inferMatMul, "matrix product with numpy batch broadcasting"});
  r.add({"Gemm",
         2,
         3,
         1,
         1,
         {floatAttr("alpha"), floatAttr("beta"), intAttr("transA"), intAttr("transB")},
         inferGemm,
         "alpha * A' B' + beta * C"});
  r.add({"Conv",
         2,
         3,
         1,
         1,
         {stringAttr("auto_pad"), intsAttr("dilations"), intAttr("group"), intsAttr("kernel_shape"),
          intsAttr("pads"), intsAttr("strides")},
         inferConv,
         "N-D grouped convolution"});
  std::vector<AttrSpec> poolAttrs = {stringAttr("auto_pad"), intAttr("ceil_mode"),
                                     intsAttr("dilations"),  {"kernel_shape", AttrKind::Ints, true},
                                     intsAttr("pads"),       intsAttr("strides")};
  std::vector<AttrSpec> avgAttrs = poolAttrs, maxAttrs = poolAttrs;
  avgAttrs.push_back(intAttr("count_include_pad"));
  maxAttrs.push_back(intAttr("storage_order"));
  r.add({"AveragePool", 1, 1, 1, 1, avgAttrs, inferPool, "N-D average pooling"});
  r.add({"MaxPool", 1, 1, 1, 2, maxAttrs, inferPool, "N-D max pooling, optionally with argmax indices"});
  r.add({"GlobalAveragePool", 1, 1, 1, 1, {}, inferGlobalPool, "mean over the spatial dims"});
  r.add({"GlobalMaxPool", 1, 1, 1, 1, {}, inferGlobalPool, "max over the spatial dims"});
  r.add({"Softmax", 1, 1, 1, 1, {intAttr("axis")}, inferAxiswise, "softmax along an axis"});
  r.add({"LogSoftmax", 1, 1, 1, 1, {intAttr("axis")}, inferAxiswise, "log of softmax along an axis"});
  r.add({"Hardmax",
         1,
         1,
         1,
         1,
         {intAttr("axis")},
         inferAxiswise,
         "1 at the first maximum along an axis, else 0"});
  r.add({"LayerNormalization",
         2,
         3,
         1,
         3,
         {intAttr("axis"), floatAttr("epsilon"), intAttr("stash_type")},
         inferLayerNorm,
         "normalizes over the trailing dims from axis, then scales and shifts"});
  r.add({"BatchNormalization",
         5,
         5,
         1,
         3,
         {floatAttr("epsilon"), floatAttr("momentum"), intAttr("training_mode")},
         inferBatchNorm,
         "per-channel normalization by given (or, training, batch) statistics"});
  r.add({"InstanceNormalization",
         3,
         3,
         1,
         1,
         {floatAttr("epsilon")},
         inferInstanceNorm,
         "per-sample, per-channel normalization over the spatial dims"});
  r.add({"MeanVarianceNormalization",
         1,
         1,
         1,
         1,
         {intsAttr("axes")},
         inferMeanVarianceNorm,
         "(X - mean) / std over the given axes"});
  r.add({"Einsum", 1, -1, 1, 1, {{"equation", AttrKind::String, true}}, inferEinsum, "Einstein summation"});

  // Costs (etac/passes/CostModel.h): products by their multiply-adds, norms
  // and softmax by fixed per-element counts.
  r.describe("MatMul", 0, [](const Op &, const CostShapes &s) {
    const std::vector<int64_t> &a = s.in.at(0), &out = s.out.at(0);
    double k = static_cast<double>(a.back());
    return productCost(numel(out) / static_cast<double>(out.back()), k, static_cast<double>(out.back()));
  });
  r.describe("Gemm", 0, [](const Op &op, const CostShapes &s) {
    const std::vector<int64_t> &a = s.in.at(0), &out = s.out.at(0);
    double k = static_cast<double>(op.getInt("transA", 0) ? a[0] : a[1]);
    OpCost c = productCost(static_cast<double>(out[0]), k, static_cast<double>(out[1]));
    if (s.has(2)) c.flops += numel(out);
    return c;
  });
  r.describe("Conv", 0, [](const Op &, const CostShapes &s) {
    const std::vector<int64_t> &w = s.in.at(1), &out = s.out.at(0);
    double window = numel(w) / static_cast<double>(w[0]);  // Cin/group * kernel
    OpCost c = productCost(numel(out), window, 1);
    if (s.has(2)) c.flops += numel(out);
    return c;
  });
  r.describe("Softmax", 0, perResultElement(5));
  r.describe("LogSoftmax", 0, perResultElement(5));
  r.describe("LayerNormalization", 0, perResultElement(8));
}

}  // namespace etac
