#include "etac/passes/TokenLayout.h"

#include <llvm/Support/JSON.h>

#include <algorithm>
#include <functional>
#include <map>
#include <optional>
#include <set>

#include "etac/ir/Error.h"
#include "etac/ir/OpKinds.h"

namespace etac {

int64_t TokenLayout::visualTokens() const {
  int64_t n = 0;
  for (const VisualSegment &s : visual) n += s.length;
  return n;
}

int64_t TokenLayout::views() const {
  int64_t n = 0;
  for (const VisualSegment &s : visual) n = std::max(n, s.view + 1);
  return n;
}

std::vector<int64_t> TokenLayout::attribute() const {
  std::vector<int64_t> a;
  for (const VisualSegment &s : visual) a.insert(a.end(), {s.offset, s.length, s.view});
  return a;
}

TokenLayout parseTokenLayout(const std::string &text) {
  const char *what = "metadata etac.token_layout";
  llvm::Expected<llvm::json::Value> parsed = llvm::json::parse(text);
  if (!parsed) fail(what, ": not valid JSON: ", llvm::toString(parsed.takeError()));
  const llvm::json::Object *root = parsed->getAsObject();
  const llvm::json::Array *segs = root ? root->getArray("segments") : nullptr;
  if (!segs) fail(what, ": no \"segments\" array");
  TokenLayout layout;
  layout.source = what;
  int64_t end = 0;
  for (size_t i = 0; i < segs->size(); ++i) {
    const llvm::json::Object *s = (*segs)[i].getAsObject();
    llvm::Optional<llvm::StringRef> kind;
    if (s) kind = s->getString("kind");
    if (!kind) fail(what, ": segment ", i, " has no \"kind\"");
    if (*kind != "visual") continue;
    llvm::Optional<int64_t> offset = s->getInteger("offset"), length = s->getInteger("length"),
                            view = s->getInteger("view");
    if (!offset || !length || !view)
      fail(what, ": visual segment ", i, " needs integer \"offset\", \"length\" and \"view\"");
    if (*offset < end || *length <= 0 || *view < 0)
      fail(what, ": visual segment ", i, " (offset ", *offset, ", length ", *length, ", view ", *view,
           ") overlaps the previous one or is empty");
    layout.visual.push_back({*offset, *length, *view});
    end = *offset + *length;
  }
  if (layout.visual.empty()) fail(what, ": no visual segment");
  return layout;
}

namespace {

// Whether `v` depends on a floating-point graph input (the images).
class ImageDependence {
 public:
  explicit ImageDependence(const Graph &g) : g_(g) {}
  bool operator()(const Value *v) {
    auto it = memo_.find(v);
    if (it != memo_.end()) return it->second;
    bool r = false;
    if (!v->producer)
      r = g_.isGraphInput(v) && isFloat(v->type.dtype);
    else
      for (const Value *in : v->producer->inputs) r = r || (in && (*this)(in));
    return memo_[v] = r;
  }

 private:
  const Graph &g_;
  std::map<const Value *, bool> memo_;
};

// ---- the camera axis, traced back to the images input ----
//
// A factor of C cameras is tracked through the ops that compute a value: at
// value v it is the factor of size `c` of axis `axis`, with `outer` indices
// of that axis before it (the axis splits as [outer, c, rest]). Reshapes map
// it by flat extents (the factor must lie within one axis on both sides),
// Transposes by their permutation; ops that keep the axis (element-wise,
// Linear and norms on another axis, reductions and Concats over other axes,
// Conv's batch, attention's rows, block bodies) pass it to their data
// operand. It must arrive at the images input's camera axis (the axis
// before the 3 colour channels), whole. Anything else stops the trace and
// says where.
struct Factor {
  const Value *v;
  int64_t axis, outer, c;
};

std::optional<std::vector<int64_t>> staticShape(const Value &v) {
  if (!v.type.ranked) return std::nullopt;
  std::vector<int64_t> s;
  for (const Dim &d : v.type.dims) {
    if (!d.isConstant()) return std::nullopt;
    s.push_back(d.value());
  }
  return s;
}

int64_t product(const std::vector<int64_t> &s, size_t from, size_t to) {
  int64_t p = 1;
  for (size_t i = from; i < to; ++i) p *= s[i];
  return p;
}

bool isConst(const Value *v) {
  return constantOf(v) != nullptr;
}

std::optional<std::vector<int64_t>> constInts(const Value *v) {
  if (!isConst(v) || isFloat(v->type.dtype)) return std::nullopt;
  return v->producer->getTensor("value").toInts();
}

int64_t normAxis(int64_t a, size_t rank) {
  return a < 0 ? a + static_cast<int64_t>(rank) : a;
}

// The camera axis of the images input: the one before the 3 colour
// channels (rank >= 5: [.., C, 3, H, W]); -1 if none.
int64_t cameraAxisOf(const Value &images) {
  auto s = staticShape(images);
  if (!s || s->size() < 5 || (*s)[s->size() - 3] != 3) return -1;
  return static_cast<int64_t>(s->size()) - 4;
}

class CameraTrace {
 public:
  explicit CameraTrace(ImageDependence &fromImages) : fromImages_(fromImages) {}
  std::string stoppedAt;  // why the last trace failed

  // Whether the factor reaches the images' camera axis, whole.
  bool reaches(Factor f) {
    std::vector<const Op *> blocks;  // the Blocks whose bodies the trace is in
    for (int steps = 0; steps < 100000; ++steps) {
      const Op *p = f.v->producer;
      if (!p && !blocks.empty()) {  // a body input: the block's operand
        const std::vector<Value *> &ins = blocks.back()->regions.at(0)->inputs;
        auto it = std::find(ins.begin(), ins.end(), f.v);
        if (it == ins.end()) return stop("a value of a block body without a producer");
        f.v = blocks.back()->input(it - ins.begin());
        blocks.pop_back();
        continue;
      }
      if (!p) {
        int64_t axis = cameraAxisOf(*f.v);
        auto s = staticShape(*f.v);
        if (axis >= 0 && f.axis == axis && f.outer == 1 && s && (*s)[axis] == f.c) return true;
        return stop("the input '" + f.v->name + "' " + f.v->type.str() + " at axis " +
                    std::to_string(f.axis) + ", which is not the images' camera axis");
      }
      if (p->kind == kind::Block) {  // into the body
        blocks.push_back(p);
        f.v = p->regions.at(0)->outputs.at(f.v->resultIndex);
        continue;
      }
      std::optional<Factor> next = step(*p, f);
      if (!next) return false;
      f = *next;
    }
    return stop("a chain of more than 100000 ops");
  }

 private:
  ImageDependence &fromImages_;

  bool stop(const std::string &why) {
    stoppedAt = why;
    return false;
  }
  std::optional<Factor> fail(const Op &p, const std::string &why) {
    stop(p.kind + " '" + p.output()->name + "': " + why);
    return std::nullopt;
  }

  // The one operand that carries the data (not constant; image-dependent
  // if several are not constant).
  const Value *dataOperand(const Op &p) {
    const Value *d = nullptr;
    int n = 0;
    for (const Value *in : p.inputs)
      if (in && !isConst(in) && in->type.dtype == p.output()->type.dtype) d = in, ++n;
    if (n > 1) {
      d = nullptr, n = 0;
      for (const Value *in : p.inputs)
        if (in && !isConst(in) && fromImages_(in)) d = in, ++n;
    }
    // Several full-shape operands (a residual Add): each is indexed like the
    // result, so either carries the factor; the trace still has to reach the
    // images' camera axis.
    if (n != 1)
      for (const Value *in : p.inputs)
        if (in && !isConst(in) && in->type.dims == p.output()->type.dims) return in;
    return n == 1 ? d : nullptr;
  }

  std::optional<Factor> step(const Op &p, const Factor &f) {
    const std::string &k = p.kind;
    size_t rank = f.v->type.rank();
    if (k == "Reshape" || k == "Flatten" || k == "Squeeze" || k == "Unsqueeze") {
      auto out = staticShape(*f.v), in = staticShape(*p.input(0));
      if (!out || !in) return fail(p, "a dynamic shape");
      int64_t pre = product(*out, 0, f.axis) * f.outer;
      for (size_t j = 0; j < in->size(); ++j) {
        int64_t pj = product(*in, 0, j), pj1 = pj * (*in)[j];
        if (pj <= pre && pre * f.c <= pj1 && pre % pj == 0 && pj1 % (pre * f.c) == 0 && (*in)[j] > 1)
          return Factor{p.input(0), static_cast<int64_t>(j), pre / pj, f.c};
      }
      return fail(p, "the camera factor is split across axes");
    }
    if (k == "Transpose") {
      std::vector<int64_t> perm = p.getInts("perm", {});
      if (perm.size() != rank) return fail(p, "no perm");
      return Factor{p.input(0), perm[f.axis], f.outer, f.c};
    }
    if (k == "Gather") {  // output axes: [0, a) input's, [a, a + r) the indices', then input's after a
      int64_t a = normAxis(p.getInt("axis", 0), p.input(0)->type.rank());
      int64_t r = static_cast<int64_t>(p.input(1)->type.rank());
      if (f.axis < a) return Factor{p.input(0), f.axis, f.outer, f.c};
      if (f.axis >= a + r) return Factor{p.input(0), f.axis - r + 1, f.outer, f.c};
      return fail(p, "it gathers along the camera axis");
    }
    if (k == "Pad") {  // an axis without padding is kept
      auto pads = constInts(p.input(1));
      if (!pads || pads->size() != 2 * rank) return fail(p, "non-constant pads");
      if ((*pads)[f.axis] != 0 || (*pads)[f.axis + rank] != 0) return fail(p, "it pads the camera axis");
      return Factor{p.input(0), f.axis, f.outer, f.c};
    }
    if (k == "Concat" || k == "Split" || k == "Slice" || k == "ReduceMean" || k == "ReduceSum" ||
        k == "Softmax") {
      // Over other axes only.
      std::vector<int64_t> axes;
      if (k == "Concat" || k == "Softmax" || k == "Split")
        axes = {normAxis(p.getInt("axis", k == "Softmax" ? -1 : 0), p.input(0)->type.rank())};
      else if (k == "Slice") {
        auto a = constInts(p.input(3));
        if (!a) return fail(p, "non-constant axes");
        axes = *a;
      } else {
        auto a = p.hasAttr("axes") ? std::optional(p.getInts("axes")) : constInts(p.input(1));
        if (!a) return fail(p, "no constant axes");
        axes = *a;
      }
      size_t inRank = p.input(0)->type.rank();
      for (int64_t &a : axes) a = normAxis(a, inRank);
      bool keep =
          k == "Concat" || k == "Split" || k == "Slice" || k == "Softmax" || p.getInt("keepdims", 1) == 1;
      int64_t inAxis = f.axis;
      if (!keep)
        for (int64_t a : axes)
          if (a <= inAxis) ++inAxis;
      for (int64_t a : axes)
        if (a == inAxis) return fail(p, "it acts on the camera axis");
      const Value *d = k == "Concat" ? dataOperand(p) : p.input(0);
      if (!d) return fail(p, "no single image-dependent operand");
      return Factor{d, inAxis, f.outer, f.c};
    }
    // Ops that keep every axis but the last (or all): element-wise, Linear,
    // norms, activations, MatMul by a constant, Conv's batch, attention rows.
    static const std::set<std::string> lastAxis = {"Linear", "MatMul",    "LayerNormalization", "RMSNorm",
                                                   "SwiGLU", "Attention", "ILSAAttention",      "Gemm"};
    static const std::set<std::string> elementwise = {
        "Add", "Sub",  "Mul",      "Div", "GELU", "SiLU", "Relu",  "Sigmoid", "Tanh",
        "Erf", "Cast", "Identity", "Neg", "Sqrt", "Pow",  "Where", "Dropout"};
    if (k == "MatMul" && f.axis < static_cast<int64_t>(rank) - 2) {  // a batch axis, maybe broadcast
      const Value *d = dataOperand(p);
      if (!d || d->type.rank() != rank) return fail(p, "no single data operand of the same rank");
      return Factor{d, f.axis, f.outer, f.c};
    }
    if (k == "Conv") {
      if (f.axis != 0) return fail(p, "the camera factor is not its batch axis");
      return Factor{p.input(0), 0, f.outer, f.c};
    }
    if (lastAxis.count(k) || elementwise.count(k)) {
      if (lastAxis.count(k) && f.axis == static_cast<int64_t>(rank) - 1)
        return fail(p, "it acts on the camera axis");
      const Value *d = lastAxis.count(k) ? p.input(0) : dataOperand(p);
      if (!d || d->type.rank() != rank) return fail(p, "no single data operand of the same rank");
      return Factor{d, f.axis, f.outer, f.c};
    }
    return fail(p, "not an op the camera trace knows");
  }
};

struct Part {
  int64_t length;
  bool visual;
  int64_t view;  // for interleaved parts; -1: number it later
};

bool staticDim(const Value &v, size_t i, int64_t &out) {
  if (!v.type.ranked || v.type.rank() <= i || !v.type.dims[i].isConstant()) return false;
  out = v.type.dims[i].value();
  return true;
}

int64_t concatAxis(const Op &op) {
  int64_t axis = op.getInt("axis");
  size_t rank = op.output()->type.rank();
  return axis < 0 ? axis + static_cast<int64_t>(rank) : axis;
}

// The parts of an operand of the assembling Concat; false if it cannot tell.
// The images input (with a camera axis) that `v` is computed from, or null.
const Value *imagesInput(const Graph &g, const Value &v) {
  const Value *found = nullptr;
  for (const Value *in : g.inputs) {
    if (!isFloat(in->type.dtype) || cameraAxisOf(*in) < 0) continue;
    std::vector<const Value *> work{&v};
    std::set<const Value *> seen;
    while (!work.empty()) {
      const Value *w = work.back();
      work.pop_back();
      if (!w || !seen.insert(w).second) continue;
      if (w == in) found = in;
      if (w->producer)
        for (const Value *x : w->producer->inputs) work.push_back(x);
    }
  }
  return found;
}

// `separateOperands`: how many operands of the assembling Concat are visual;
// as many as there are cameras, each is one camera, in sequence order.
void partsOf(const Graph &g, const Value &v, size_t seqAxis, ImageDependence &fromImages,
             int64_t separateOperands, std::vector<Part> &parts, bool &dynamicText) {
  if (!fromImages(&v)) {
    int64_t n;
    if (staticDim(v, seqAxis, n))
      parts.push_back({n, false, -1});
    else
      dynamicText = true, parts.push_back({-1, false, -1});
    return;
  }
  const Op *p = v.producer;
  // Reshape [1, C, S, D] -> [1, C*S, D] of a Concat along axis 2: per camera.
  if (seqAxis == 1 && p && p->kind == kind::Reshape && p->input(0)->producer &&
      p->input(0)->producer->kind == kind::Concat) {
    const Op &cat = *p->input(0)->producer;
    int64_t cams;
    if (cat.output()->type.rank() == 4 && concatAxis(cat) == 2 && staticDim(*cat.output(), 1, cams) &&
        v.type.rank() == 3) {
      for (int64_t c = 0; c < cams; ++c)
        for (const Value *in : cat.inputs) {
          int64_t n;
          if (!staticDim(*in, 2, n))
            fail("token layout: a per-camera part '", in->name, "' has a dynamic length");
          parts.push_back({n, fromImages(in), c});
        }
      return;
    }
  }
  int64_t n;
  if (!staticDim(v, seqAxis, n)) fail("token layout: visual operand '", v.name, "' has a dynamic length");
  // All cameras in one operand: their boundaries come from the camera axis
  // of the images input, traced back from the operand's sequence axis.
  const Value *images = imagesInput(g, v);
  int64_t cams = images ? images->type.dims[cameraAxisOf(*images)].value() : 1;
  if (cams > 1) {
    CameraTrace trace(fromImages);
    if (trace.reaches({&v, static_cast<int64_t>(seqAxis), 1, cams}) && n % cams == 0) {
      for (int64_t c = 0; c < cams; ++c) parts.push_back({n / cams, true, c});
      return;
    }
    // Gather(X, c) of one index along X's camera axis: camera c's tokens.
    if (p && p->kind == kind::Gather && p->input(1)->type.rank() == 0) {
      auto index = constInts(p->input(1));
      const Value *x = p->input(0);
      int64_t axis = normAxis(p->getInt("axis", 0), x->type.rank()), size;
      if (index && index->size() == 1 && staticDim(*x, axis, size) && size == cams &&
          trace.reaches({x, axis, 1, cams})) {
        parts.push_back({n, true, ((*index)[0] + cams) % cams});
        return;
      }
    }
    // A Slice of such a value along the sequence: one camera's tokens.
    if (seqAxis == 1 && p && p->kind == kind::Slice && p->inputs.size() >= 4) {
      auto st = constInts(p->input(1)), en = constInts(p->input(2)), ax = constInts(p->input(3));
      int64_t total;
      const Value *x = p->input(0);
      if (st && en && ax && st->size() == 1 && ax->size() == 1 && normAxis((*ax)[0], 3) == 1 &&
          (p->inputs.size() < 5 || constInts(p->input(4)) == std::vector<int64_t>{1}) &&
          staticDim(*x, 1, total) && total % cams == 0 && trace.reaches({x, 1, 1, cams})) {
        int64_t per = total / cams, start = (*st)[0], view = start / per;
        if (start >= 0 && start + n <= (view + 1) * per) {
          parts.push_back({n, true, view});
          return;
        }
      }
    }
    if (separateOperands < cams)
      fail("token layout: cannot tell the camera boundaries in visual operand '", v.name, "' ", v.type.str(),
           ": the ", cams, " cameras of the images input '", images->name, "' ", images->type.str(),
           " could not be traced to its sequence axis (stopped at ", trace.stoppedAt, ")");
  }
  parts.push_back({n, true, -1});
}

TokenLayout traceLayout(const Graph &g, const Value &llmInput) {
  // The assembling Concat, maybe behind ops that keep the shape (a Cast, a
  // scale or bias by a constant).
  const Value *seq = &llmInput;
  while (seq->producer && seq->producer->kind != kind::Concat) {
    const Op *p = seq->producer;
    const Value *data = nullptr;
    int n = 0;
    for (const Value *in : p->inputs)
      if (in && !isConst(in)) data = in, ++n;
    if (n != 1 || p->outputs.size() != 1 || data->type != TensorType(data->type.dtype, seq->type.dims) ||
        (p->kind != kind::Cast && p->kind != kind::Mul && p->kind != kind::Add && p->kind != kind::Identity &&
         p->kind != kind::Dropout))
      break;
    seq = data;
  }
  // [L, D] unsqueezed to [1, L, D]: the sequence is axis 0 of the Concat.
  size_t seqAxis = 1;
  if (seq->producer && seq->producer->kind == kind::Unsqueeze && seq->type.rank() == 3 &&
      constInts(seq->producer->input(1)) == std::vector<int64_t>{0}) {
    seq = seq->producer->input(0);
    seqAxis = 0;
  }
  const Op *cat = seq->producer;
  if (!cat || cat->kind != kind::Concat || seq->type.rank() != seqAxis + 2 ||
      concatAxis(*cat) != static_cast<int64_t>(seqAxis))
    fail("token layout: the graph has no metadata etac.token_layout and the LLM input '", llmInput.name,
         "' is not a Concat along the sequence axis, so the visual tokens cannot be located");
  ImageDependence fromImages(g);
  int64_t separate = 0;
  for (const Value *in : cat->inputs) separate += fromImages(in);
  std::vector<Part> parts;
  std::vector<const Value *> operandOf;  // the Concat operand of each part, for messages
  bool dynamicText = false;
  for (const Value *in : cat->inputs) {
    partsOf(g, *in, seqAxis, fromImages, separate, parts, dynamicText);
    operandOf.resize(parts.size(), in);
  }
  // Offsets: static up to the first text of dynamic length; after the last
  // one, relative to the end of the sequence (negative, etac/ir/Ilsa.h), the
  // tail after it being static. Visual tokens between two dynamic texts have
  // neither.
  size_t firstDynamic = parts.size(), lastDynamic = 0;
  for (size_t i = 0; i < parts.size(); ++i)
    if (parts[i].length < 0) firstDynamic = std::min(firstDynamic, i), lastDynamic = i;
  std::vector<int64_t> offsets(parts.size(), 0);
  for (size_t i = 0, offset = 0; i < firstDynamic && i < parts.size(); offset += parts[i].length, ++i)
    offsets[i] = static_cast<int64_t>(offset);
  if (firstDynamic < parts.size())
    for (size_t i = parts.size(), fromEnd = 0; i-- > lastDynamic + 1;) {
      fromEnd += parts[i].length;
      offsets[i] = -static_cast<int64_t>(fromEnd);
    }
  TokenLayout layout;
  layout.source = "graph structure";
  int64_t nextView = 0;
  for (size_t i = 0; i < parts.size(); ++i) {
    const Part &pt = parts[i];
    if (!pt.visual) continue;
    if (i > firstDynamic && i < lastDynamic)
      fail("token layout: visual tokens of '", operandOf[i]->name,
           "' lie between two texts of dynamic length, so their offset is neither static nor relative to the "
           "end "
           "of the sequence (the ILSA ops take one or the other)");
    int64_t view = pt.view >= 0 ? pt.view : nextView;
    layout.visual.push_back({offsets[i], pt.length, view});
    nextView = std::max(nextView, view + 1);
  }
  if (layout.visual.empty())
    fail("token layout: no operand of the LLM input Concat '", llmInput.name, "' depends on the image input");
  return layout;
}

}  // namespace

TokenLayout findTokenLayout(const Graph &g, const Value &llmInput) {
  auto it = g.metadata.find("etac.token_layout");
  if (it != g.metadata.end()) return parseTokenLayout(it->second);
  return traceLayout(g, llmInput);
}

}  // namespace etac
