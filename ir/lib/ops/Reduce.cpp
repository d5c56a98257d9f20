// Reduction op definitions: the Reduce* family (axes as an attribute, except
// ReduceSum whose axes are an optional input), ArgMax/ArgMin and CumSum.
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "OpUtil.h"

namespace etac {
namespace {

void requireNumeric(InferContext &c) {
  if (c.in(0).dtype == DType::Bool) c.error("operand 0 must be numeric, got bool");
}

// The result type of reducing `x` over `axes` (empty: all axes).
TensorType reduceKnownAxes(InferContext &c, const TensorType &x, const std::vector<int64_t> &axes,
                           bool keepdims) {
  if (!x.ranked) {
    // Reducing everything without keepdims gives a scalar whatever the rank.
    if (axes.empty() && !keepdims) return TensorType(x.dtype, {});
    return TensorType::unranked(x.dtype);
  }
  int64_t rank = static_cast<int64_t>(x.rank());
  std::set<int64_t> reduced;
  for (int64_t a : axes)
    if (!reduced.insert(ops::normAxis(c, a, rank)).second)
      c.error("axis " + std::to_string(a) + " is repeated");
  std::vector<Dim> dims;
  for (int64_t i = 0; i < rank; ++i) {
    bool r = axes.empty() || reduced.count(i);
    if (!r)
      dims.push_back(x.dims[i]);
    else if (keepdims)
      dims.push_back(Dim(1));
  }
  return TensorType(x.dtype, std::move(dims));
}

// The result type when the axes are a non-constant operand of type `axesType`:
// the rank may still be known, the reduced dims are not.
TensorType reduceUnknownAxes(const TensorType &x, const TensorType &axesType, bool keepdims,
                             bool noopWithEmptyAxes) {
  if (!x.ranked) return TensorType::unranked(x.dtype);
  if (keepdims) {
    std::vector<Dim> dims;
    for (const Dim &d : x.dims) dims.push_back(d == Dim(1) ? d : Dim::unknown());
    return TensorType(x.dtype, std::move(dims));
  }
  if (!axesType.ranked || axesType.rank() != 1 || !axesType.dims[0].isConstant())
    return TensorType::unranked(x.dtype);
  int64_t n = axesType.dims[0].value();
  if (n == 0) return noopWithEmptyAxes ? x : TensorType(x.dtype, {});
  int64_t rank = static_cast<int64_t>(x.rank());
  return TensorType(x.dtype, std::vector<Dim>(std::max<int64_t>(rank - n, 0), Dim::unknown()));
}

void inferReduceAttrAxes(InferContext &c) {
  requireNumeric(c);
  bool keepdims = c.op.getInt("keepdims", 1) != 0;
  c.results.push_back(reduceKnownAxes(c, c.in(0), c.op.getInts("axes", {}), keepdims));
}

void inferReduceSum(InferContext &c) {
  requireNumeric(c);
  bool keepdims = c.op.getInt("keepdims", 1) != 0;
  bool noop = c.op.getInt("noop_with_empty_axes", 0) != 0;
  const TensorType &x = c.in(0);
  if (!c.has(1)) {
    c.results.push_back(noop ? x : reduceKnownAxes(c, x, {}, keepdims));
    return;
  }
  const TensorType &axesType = c.in(1);
  if (axesType.dtype != DType::I64) c.error("axes must be i64, got " + axesType.str());
  if (axesType.ranked && axesType.rank() != 1) c.error("axes must be 1-D, got " + axesType.str());
  std::optional<std::vector<int64_t>> axes = ops::constInts(c, 1);
  if (!axes) {
    c.results.push_back(reduceUnknownAxes(x, axesType, keepdims, noop));
    return;
  }
  c.results.push_back(axes->empty() && noop ? x : reduceKnownAxes(c, x, *axes, keepdims));
}

void inferArgReduce(InferContext &c) {
  requireNumeric(c);
  const TensorType &x = c.in(0);
  bool keepdims = c.op.getInt("keepdims", 1) != 0;
  if (!x.ranked) {
    c.results.push_back(TensorType::unranked(DType::I64));
    return;
  }
  int64_t axis = c.op.getInt("axis", 0);
  TensorType r = reduceKnownAxes(c, x, {axis}, keepdims);
  r.dtype = DType::I64;
  c.results.push_back(r);
}

void inferCumSum(InferContext &c) {
  requireNumeric(c);
  const TensorType &x = c.in(0), &axisType = c.in(1);
  if (axisType.dtype != DType::I32 && axisType.dtype != DType::I64)
    c.error("axis must be i32 or i64, got " + axisType.str());
  if (axisType.isStatic() && axisType.numElements() != 1)
    c.error("axis must be a scalar, got " + axisType.str());
  if (std::optional<std::vector<int64_t>> axis = ops::constInts(c, 1); axis && x.ranked)
    ops::normAxis(c, axis->at(0), static_cast<int64_t>(x.rank()));
  c.results.push_back(x);
}

}  // namespace

void registerReduceOps(OpRegistry &r) {
  const std::vector<AttrSpec> attrAxes = {{"axes", AttrKind::Ints}, {"keepdims", AttrKind::Int}};
  const std::pair<const char *, const char *> withAttrAxes[] = {
      {"ReduceMean", "mean"},
      {"ReduceMax", "maximum"},
      {"ReduceMin", "minimum"},
      {"ReduceProd", "product"},
      {"ReduceL1", "sum of |x|"},
      {"ReduceL2", "sqrt of the sum of x^2"},
      {"ReduceSumSquare", "sum of x^2"},
      {"ReduceLogSum", "log of the sum"},
      {"ReduceLogSumExp", "log of the sum of e^x"},
  };
  for (auto [name, what] : withAttrAxes)
    r.add(OpDef{name, 1, 1, 1, 1, attrAxes, inferReduceAttrAxes,
                std::string(what) + " over the axes attribute (default all)"});

  r.add(OpDef{"ReduceSum",
              1,
              2,
              1,
              1,
              {{"keepdims", AttrKind::Int}, {"noop_with_empty_axes", AttrKind::Int}},
              inferReduceSum,
              "sum over the axes operand (absent or empty: all, or none)"});

  const std::vector<AttrSpec> argAttrs = {
      {"axis", AttrKind::Int}, {"keepdims", AttrKind::Int}, {"select_last_index", AttrKind::Int}};
  r.add(OpDef{"ArgMax", 1, 1, 1, 1, argAttrs, inferArgReduce, "index of the maximum along axis"});
  r.add(OpDef{"ArgMin", 1, 1, 1, 1, argAttrs, inferArgReduce, "index of the minimum along axis"});

  r.add(OpDef{"CumSum",
              2,
              2,
              1,
              1,
              {{"exclusive", AttrKind::Int}, {"reverse", AttrKind::Int}},
              inferCumSum,
              "running sum along the axis operand"});
  // One FLOP per operand element (ArgMax/ArgMin and CumSum too).
  for (const std::string &k : r.names())
    if (k.rfind("Reduce", 0) == 0 || k == "ArgMax" || k == "ArgMin" || k == "CumSum")
      r.describe(k, 0, perOperandElement(1));
}

}  // namespace etac
