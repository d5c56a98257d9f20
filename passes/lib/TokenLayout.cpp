#include "etac/passes/TokenLayout.h"

#include <llvm/Support/JSON.h>

#include <algorithm>
#include <functional>
#include <map>

#include "etac/ir/Error.h"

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
    if (!v->producer) r = g_.isGraphInput(v) && isFloat(v->type.dtype);
    else
      for (const Value *in : v->producer->inputs) r = r || (in && (*this)(in));
    return memo_[v] = r;
  }

 private:
  const Graph &g_;
  std::map<const Value *, bool> memo_;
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
void partsOf(const Value &v, ImageDependence &fromImages, std::vector<Part> &parts, bool &dynamicText) {
  if (!fromImages(&v)) {
    int64_t n;
    if (staticDim(v, 1, n)) parts.push_back({n, false, -1});
    else dynamicText = true, parts.push_back({-1, false, -1});
    return;
  }
  const Op *p = v.producer;
  // Reshape [1, C, S, D] -> [1, C*S, D] of a Concat along axis 2: per camera.
  if (p && p->kind == "Reshape" && p->input(0)->producer && p->input(0)->producer->kind == "Concat") {
    const Op &cat = *p->input(0)->producer;
    int64_t cams;
    if (cat.output()->type.rank() == 4 && concatAxis(cat) == 2 && staticDim(*cat.output(), 1, cams) &&
        v.type.rank() == 3) {
      for (int64_t c = 0; c < cams; ++c)
        for (const Value *in : cat.inputs) {
          int64_t n;
          if (!staticDim(*in, 2, n)) fail("token layout: a per-camera part '", in->name, "' has a dynamic length");
          parts.push_back({n, fromImages(in), c});
        }
      return;
    }
  }
  int64_t n;
  if (!staticDim(v, 1, n)) fail("token layout: visual operand '", v.name, "' has a dynamic length");
  parts.push_back({n, true, -1});
}

TokenLayout traceLayout(const Graph &g, const Value &llmInput) {
  const Op *cat = llmInput.producer;
  if (!cat || cat->kind != "Concat" || llmInput.type.rank() != 3 || concatAxis(*cat) != 1)
    fail("token layout: the graph has no metadata etac.token_layout and the LLM input '", llmInput.name,
         "' is not a Concat along the sequence axis, so the visual tokens cannot be located");
  ImageDependence fromImages(g);
  std::vector<Part> parts;
  bool dynamicText = false;
  TokenLayout layout;
  layout.source = "graph structure";
  int64_t offset = 0, nextView = 0;
  for (const Value *in : cat->inputs) {
    size_t first = parts.size();
    partsOf(*in, fromImages, parts, dynamicText);
    for (size_t i = first; i < parts.size(); ++i) {
      const Part &pt = parts[i];
      if (pt.visual) {
        if (offset < 0)
          fail("token layout: visual tokens of '", in->name, "' follow text of dynamic length; not supported");
        int64_t view = pt.view >= 0 ? pt.view : nextView;
        layout.visual.push_back({offset, pt.length, view});
        nextView = std::max(nextView, view + 1);
      }
      offset = (pt.length < 0 || offset < 0) ? -1 : offset + pt.length;
    }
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
