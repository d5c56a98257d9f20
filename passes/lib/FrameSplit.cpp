// Cutting a graph at its frame-separable prefix: see
// etac/passes/FrameSeparable.h (FrameSplit).
#include <algorithm>
#include <cstring>

#include "etac/ir/Error.h"
#include "etac/ir/OpKinds.h"
#include "etac/ir/OpRegistry.h"
#include "etac/ir/Verifier.h"
#include "etac/passes/FrameSeparable.h"

namespace etac {

namespace {

std::vector<int64_t> staticDims(const TensorType &t) {
  std::vector<int64_t> s;
  for (const Dim &d : t.dims) s.push_back(d.value());
  return s;
}

// The type of a per-frame value for one frame: its frame factor's F gone.
TensorType oneFrame(const TensorType &t, const FrameFactor &f, int64_t frames) {
  TensorType r = t;
  r.dims[f.axis] = Dim(t.dims[f.axis].value() / frames);
  return r;
}

Value *shapeConstant(Graph &g, const std::string &hint, const std::vector<int64_t> &shape, const Op *before) {
  Tensor t = Tensor::fromVector(DType::I64, {static_cast<int64_t>(shape.size())}, shape);
  Op *c = g.addOp(kind::Constant, {}, {{"value", t}}, {{hint, t.type()}}, before);
  return c->output();
}

// Clones the constant-computed value `v` (and what it is made of) into `dst`.
Value *materialize(Graph &dst, const Value *v, ValueMap &map) {
  if (!v) return nullptr;
  if (auto it = map.find(v); it != map.end()) return it->second;
  if (!v->producer) fail("frame split: %", v->name, " is not computed from constants or one frame");
  for (const Value *in : v->producer->inputs) materialize(dst, in, map);
  cloneOp(dst, *v->producer, map);
  return map.at(v);
}

// Operands of `op` broadcast against its result along the frame axis `f`
// (right-aligned), so a constant one may span the F frames.
bool broadcastsOperands(const Op &op, const FrameFactor &f) {
  if (opHas(op, kElementwise) || op.kind == kind::Concat) return true;
  return op.kind == kind::MatMul && f.axis + 2 < static_cast<int64_t>(op.output()->type.rank());
}

// Frame slot 0 of constant `t` whose axis `b` spans the F frames as `f`
// says (its values repeat along them: findFramePrefix checked).
Tensor firstFrame(const Tensor &t, int64_t b, const FrameFactor &f, int64_t frames) {
  std::vector<int64_t> shape = t.shape();
  int64_t pre = f.outer, post = f.inner;
  for (int64_t i = 0; i < b; ++i) pre *= shape[i];
  for (size_t i = b + 1; i < shape.size(); ++i) post *= shape[i];
  shape[b] /= frames;
  Tensor r(t.dtype(), shape);
  size_t run = static_cast<size_t>(post) * dtypeSize(t.dtype());
  for (int64_t p = 0; p < pre; ++p)
    std::memcpy(static_cast<char *>(r.raw()) + p * run, static_cast<const char *>(t.raw()) + p * frames * run,
                run);
  return r;
}

}  // namespace

void copyFrameIntoWindow(const void *frame, void *window, int64_t slot, int64_t frames, int64_t pre,
                         int64_t post, size_t elemSize) {
  const char *src = static_cast<const char *>(frame);
  char *dst = static_cast<char *>(window);
  size_t run = static_cast<size_t>(post) * elemSize;
  for (int64_t p = 0; p < pre; ++p) std::memcpy(dst + ((p * frames + slot) * run), src + p * run, run);
}

FrameSplit splitFramePrefix(const Graph &g) {
  for (const auto &op : g.ops())
    if (!op->regions.empty()) fail("frame split: ", op->describe(), " has a body; inline the blocks first");
  FramePrefix p = findFramePrefix(g);
  bool arithmetic = false;
  for (const Op *op : p.ops) arithmetic = arithmetic || !opHas(*op, kNoArithmetic);
  if (!arithmetic)
    fail("no frame-separable prefix: ", p.endOp.empty() ? std::string("nothing reads the frames") : p.endOp,
         p.endMixes ? " mixes frames first: " : " is not per frame: ", p.reason);
  FrameSplit s;
  s.frames = p.frames;

  // The per-frame graph: the prefix ops on one frame.
  s.frame = std::make_unique<Graph>();
  s.frame->name = g.name + ".frame";
  ValueMap map;
  map[p.images] =
      s.frame->addInput(p.images->name, oneFrame(p.images->type, p.factors.at(p.images), p.frames));
  std::map<const Value *, TensorType> expected;
  for (const Op *op : p.ops) {
    for (const Value *in : op->inputs) materialize(*s.frame, in, map);
    Op *c = cloneOp(*s.frame, *op, map);
    // A constant operand that spans the F frames (repeating along them):
    // one frame of it.
    const FrameFactor &out = p.factors.at(op->output());
    if (broadcastsOperands(*op, out))
      for (size_t i = 0; i < op->inputs.size(); ++i) {
        const Value *v = op->input(i);
        if (!v || p.factors.count(v) || !v->type.ranked) continue;
        int64_t b = out.axis - static_cast<int64_t>(op->output()->type.rank() - v->type.rank());
        if (b < 0 || v->type.dims[b] == Dim(1)) continue;
        const Tensor *t = constantOf(v);
        if (!t)
          fail("frame split: ", op->describe(), ": ", v->name, " spans the frames and is not a constant");
        Tensor one = firstFrame(*t, b, out, p.frames);
        c->inputs[i] =
            s.frame->addOp(kind::Constant, {}, {{"value", one}}, {{v->name + ".frame", one.type()}}, c)
                ->output();
      }
    // Shapes spelt out as operands name the F frames: one frame's instead.
    if (op->kind == kind::Reshape || op->kind == kind::Expand) {
      const Value *out = op->output();
      c->inputs[1] = shapeConstant(*s.frame, out->name + ".frame_shape",
                                   staticDims(oneFrame(out->type, p.factors.at(out), p.frames)), c);
    }
    for (size_t i = 0; i < op->outputs.size(); ++i) {
      TensorType t = oneFrame(op->outputs[i]->type, p.factors.at(op->outputs[i]), p.frames);
      c->outputs[i]->type = t;
      expected[c->outputs[i]] = t;
    }
  }
  for (const Value *cut : p.cut) s.frame->outputs.push_back(map.at(cut));
  try {
    inferGraphTypes(*s.frame);
  } catch (const Error &e) {
    fail("frame split: the prefix does not type for one frame: ", e.what());
  }
  for (const auto &[v, t] : expected)
    if (v->type != t)
      fail("frame split: ", v->producer->describe(), " is ", v->type.str(), " for one frame, expected ",
           t.str());
  verifyOrThrow(*s.frame);

  // The rest: the model with the cut values as inputs.
  s.rest = cloneGraph(g);
  for (const Value *cut : p.cut) {
    Value *old = s.rest->findValue(cut->name);
    Value *in = s.rest->addInput(cut->name + ".window", cut->type);
    s.rest->replaceAllUsesWith(old, in);
    const FrameFactor &f = p.factors.at(cut);
    FrameSplit::Window w{cut->name, in->name, f, f.outer, f.inner};
    std::vector<int64_t> dims = staticDims(cut->type);
    for (int64_t i = 0; i < f.axis; ++i) w.pre *= dims[i];
    for (size_t i = f.axis + 1; i < dims.size(); ++i) w.post *= dims[i];
    s.windows.push_back(w);
  }
  s.rest->eraseDeadOps();
  Value *images = s.rest->findValue(p.images->name);
  for (const auto &op : s.rest->ops())
    for (const Value *v : op->inputs)
      if (v == images)
        fail("frame split: ", op->describe(), " reads the images outside the per-frame prefix");
  if (s.rest->isGraphOutput(images)) fail("frame split: the images input is a graph output");
  s.rest->inputs.erase(std::find(s.rest->inputs.begin(), s.rest->inputs.end(), images));
  verifyOrThrow(*s.rest);
  return s;
}

}  // namespace etac
