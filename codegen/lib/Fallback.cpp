// The runtime fallbacks (Fallback.h), one entry per kind.
#include "Fallback.h"

#include "Emit.h"
#include "Lower.h"
#include "etac/ir/Error.h"
#include "etac/ir/Ilsa.h"
#include "etac/ir/OpRegistry.h"
#include "etac/runtime/Ilsa.h"

namespace etac::codegen {

namespace {

int64_t normAxis(int64_t a, size_t rank) {
  return a < 0 ? a + int64_t(rank) : a;
}

int64_t maxOf(const Value *v, size_t axis, const std::map<std::string, int64_t> &maxDims) {
  return maxDim(v->type.dims.at(axis), maxDims);
}

void transpose(FallbackCall &c) {
  size_t r = c.op.input(0)->type.rank();
  std::vector<int64_t> perm(r);
  for (size_t i = 0; i < r; ++i) perm[i] = int64_t(r - 1 - i);
  perm = c.op.getInts("perm", perm);
  c.os << "    static const int64_t perm[] = {" << intList(perm) << "};\n"
       << "    etac::rt::transpose(" << c.rb(c.step.inputs[0]) << ", " << c.rb(c.out) << ", perm);\n";
}

// Concat of the inputs, or Split into the outputs, along the axis.
void concatOrSplit(FallbackCall &c, bool concat) {
  const std::vector<int> &many = concat ? c.step.inputs : c.step.outputs;
  int64_t axis = normAxis(c.op.getInt("axis", 0), c.op.input(0)->type.rank());
  c.os << "    const etac::rt::Buf parts[] = {";
  for (size_t i = 0; i < many.size(); ++i) c.os << (i ? ", " : "") << c.rb(many[i]);
  c.os << "};\n";
  if (concat)
    c.os << "    etac::rt::concat(parts, " << many.size() << ", " << c.rb(c.out) << ", " << axis << ");\n";
  else
    c.os << "    etac::rt::split(" << c.rb(c.step.inputs[0]) << ", parts, " << many.size() << ", " << axis
         << ");\n";
}

void slice(FallbackCall &c) {
  const Op &op = c.op;
  std::vector<int64_t> starts = constantOf(op.input(1))->toInts(), axes, steps;
  size_t r = op.input(0)->type.rank();
  if (const Tensor *t = constantOf(op.input(3)))
    axes = t->toInts();
  else
    for (size_t i = 0; i < starts.size(); ++i) axes.push_back(int64_t(i));
  for (int64_t &a : axes) a = normAxis(a, r);
  if (const Tensor *t = constantOf(op.input(4)))
    steps = t->toInts();
  else
    steps.assign(starts.size(), 1);
  c.os << "    static const int64_t starts[] = {" << intList(starts) << "}, axes[] = {" << intList(axes)
       << "}, steps[] = {" << intList(steps) << "};\n"
       << "    etac::rt::slice(" << c.rb(c.step.inputs[0]) << ", " << c.rb(c.out) << ", starts, axes, steps, "
       << starts.size() << ");\n";
}

void gather(FallbackCall &c) {
  DType it = c.op.input(1)->type.dtype;
  check(it == DType::I64 || it == DType::I32, c.op.describe(), ": Gather indices must be i64 or i32");
  int64_t axis = normAxis(c.op.getInt("axis", 0), c.op.input(0)->type.rank());
  c.os << "    char err[160];\n"
       << "    if (!etac::rt::gather(" << c.rb(c.step.inputs[0]) << ", " << c.rb(c.step.inputs[1]) << ", "
       << (it == DType::I64 ? "true" : "false") << ", " << c.rb(c.out) << ", " << axis
       << ", err, sizeof err))\n"
       << "      return Status::error(std::string(" << cppString(c.op.describe() + ": ") << ") + err);\n";
}

// ---- ILSA scoring and selection (runtime/include/etac/runtime/Ilsa.h), in
// the step's scratch memory; the sequence length is read off the shapes ----

std::string f32(FallbackCall &c, int b) {
  return "static_cast<const float *>(" + c.ptr(b) + ")";
}
std::string i64(FallbackCall &c, int b) {
  return "static_cast<const int64_t *>(" + c.ptr(b) + ")";
}
std::string dim(int b, int axis) {
  return "s" + std::to_string(b) + "[" + std::to_string(axis) + "]";
}

// The offsets as given: end-relative ones (< 0) are resolved by the runtime
// from the actual length and the op's `visual` (etac/ir/Ilsa.h).
void layout(FallbackCall &c) {
  std::vector<int64_t> segs = c.op.getInts("visual_segments");
  c.os << "    static const int64_t segs[] = {" << intList(segs) << "};\n"
       << "    const etac::rt::IlsaLayout layout{segs, " << segs.size() / 3 << ", "
       << c.op.getInt("visual", -1) << "};\n";
}

void failIf(FallbackCall &c, const std::string &call, const std::string &what) {
  c.os << "    if (!" << call << ")\n      return Status::error(" << cppString(c.op.describe() + ": " + what)
       << ");\n";
}

void ilsaAnchors(FallbackCall &c) {
  int h = c.step.inputs[0];
  layout(c);
  failIf(c,
         "etac::rt::ilsaAnchors(" + f32(c, h) + ", " + dim(h, 1) + ", " + dim(h, 2) + ", " +
             i64(c, c.step.inputs[1]) + ", layout, " + c.scratch + ", static_cast<bool *>(" + c.ptr(c.out) +
             "))",
         "visual_segments do not fit the sequence, or its positions hold another number of visual tokens");
}

// ILSAScore and ILSAProbeScore: heads, head size and scale of the product.
struct Heads {
  int64_t heads;
  std::string hd, scale;
};
Heads headsOf(FallbackCall &c) {
  int64_t heads = c.op.getInt("heads");
  return {heads, dim(c.step.inputs[0], 2) + " / " + std::to_string(heads),
          cppDouble(c.op.getFloat("scale", 0)) + "f"};
}

void ilsaScore(FallbackCall &c) {
  Heads h = headsOf(c);
  int q = c.step.inputs[0], k = c.step.inputs[1];
  failIf(c,
         "etac::rt::ilsaScore(" + f32(c, q) + ", " + f32(c, k) + ", static_cast<const bool *>(" +
             c.ptr(c.step.inputs[2]) + "), " + dim(q, 1) + ", " + std::to_string(h.heads) + ", " +
             std::to_string(c.op.getInt("kv_heads", h.heads)) + ", " + h.hd + ", " + h.scale + ", " +
             c.scratch + ", static_cast<float *>(" + c.ptr(c.out) + "))",
         "no anchor position");
}

void ilsaProbeScore(FallbackCall &c) {
  Heads h = headsOf(c);
  int q = c.step.inputs[0], k = c.step.inputs[1];
  layout(c);
  failIf(c,
         "etac::rt::ilsaProbeScore(" + f32(c, q) + ", " + f32(c, k) + ", " + i64(c, c.step.inputs[2]) + ", " +
             f32(c, c.step.inputs[3]) + ", " + dim(q, 1) + ", " + std::to_string(h.heads) + ", " + h.hd +
             ", " + h.scale + ", layout, " + c.scratch + ", static_cast<float *>(" + c.ptr(c.out) + "))",
         "no text position to probe, or visual_segments do not fit the sequence");
}

void ilsaSelect(FallbackCall &c) {
  const Op &op = c.op;
  bool scored = op.input(0) != nullptr;
  const std::vector<int> &in = c.step.inputs;
  int score = scored ? in[0] : -1, h = in[scored ? 1 : 0], pos = in[scored ? 2 : 1];
  static const std::map<std::string, std::string> strategies = {{"ilsa", "Ilsa"},
                                                                {"topk-only", "TopkOnly"},
                                                                {"random", "Random"},
                                                                {"per-view", "PerView"},
                                                                {"fastv", "FastV"}};
  layout(c);
  c.os << "    const etac::rt::IlsaSelectParams prm{layout, " << op.getInt("visual") << ", "
       << cppDouble(attrFloat(op, "prune")) << ", " << cppDouble(attrFloat(op, "recycle"))
       << ", etac::rt::IlsaStrategy::" << strategies.at(op.getString("strategy", "ilsa")) << ", "
       << op.getInt("seed", 0) << "};\n"
       << "    char err[200];\n"
       << "    if (!etac::rt::ilsaSelect(" << (scored ? f32(c, score) : std::string("nullptr")) << ", "
       << f32(c, h) << ", " << i64(c, pos) << ", " << dim(h, 1) << ", " << dim(h, 2) << ", prm, " << c.scratch
       << ", static_cast<int64_t *>(" << c.ptr(c.out) << "), err, sizeof err))\n"
       << "      return Status::error(std::string(" << cppString(op.describe() + ": ") << ") + err);\n";
}

const std::map<std::string, Fallback> &table() {
  static const std::map<std::string, Fallback> t = [] {
    std::map<std::string, Fallback> t;
    t["Transpose"].emit = transpose;
    t["Concat"].emit = [](FallbackCall &c) { concatOrSplit(c, true); };
    t["Split"].emit = [](FallbackCall &c) { concatOrSplit(c, false); };
    // Starts, axes and steps are compile-time constants.
    t["Slice"] = {[](const Op &op) {
                    for (size_t i = 1; i < op.inputs.size(); ++i)
                      if (op.inputs[i] && !constantOf(op.inputs[i])) return false;
                    return true;
                  },
                  false, 1, nullptr, slice};
    t["Gather"] = {nullptr, true, SIZE_MAX, nullptr, gather};
    t["Positions"] = {nullptr, false, 0, nullptr,
                      [](FallbackCall &c) { c.os << "    etac::rt::positions(" << c.rb(c.out) << ");\n"; }};
    t["ILSAAnchors"] = {nullptr, false, SIZE_MAX,
                        [](const Op &op, const std::map<std::string, int64_t> &m) {
                          return rt::ilsaAnchorsScratchBytes(maxOf(op.input(0), 1, m));
                        },
                        ilsaAnchors};
    t["ILSAScore"] = {nullptr, false, SIZE_MAX,
                      [](const Op &op, const std::map<std::string, int64_t> &m) {
                        return rt::ilsaScoreScratchBytes(maxOf(op.input(0), 1, m), op.getInt("heads"));
                      },
                      ilsaScore};
    t["ILSAProbeScore"] = {nullptr, false, SIZE_MAX,
                           [](const Op &op, const std::map<std::string, int64_t> &m) {
                             return rt::ilsaProbeScoreScratchBytes(
                                 maxOf(op.input(0), 1, m), maxOf(op.input(0), 2, m) / op.getInt("heads"));
                           },
                           ilsaProbeScore};
    t["ILSASelect"] = {
        nullptr, false, SIZE_MAX,
        [](const Op &op, const std::map<std::string, int64_t> &m) {
          std::vector<int64_t> segs = op.getInts("visual_segments");
          rt::IlsaSelectParams p{
              {segs.data(), int(segs.size() / 3)}, op.getInt("visual"), 0, 0, rt::IlsaStrategy::Ilsa, 0};
          return rt::ilsaSelectScratchBytes(maxOf(op.input(1), 1, m), maxOf(op.input(1), 2, m), p);
        },
        ilsaSelect};
    // Every kind named here must be an op (a misspelt one fails at startup).
    for (const auto &[kind, f] : t) OpRegistry::get().at(kind);
    return t;
  }();
  return t;
}

}  // namespace

const Fallback *fallbackFor(const Op &op) {
  auto it = table().find(op.kind);
  if (it == table().end()) return nullptr;
  if (it->second.applies && !it->second.applies(op)) return nullptr;
  return &it->second;
}

}  // namespace etac::codegen
