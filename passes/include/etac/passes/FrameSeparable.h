// The frame-separable prefix of a model: every op that, at every element of
// its result, reads one camera frame of the images input only, and computes
// the same function of that frame whatever its slot in the window (a ViT run
// image by image). A streaming runtime computes it once per new frame and
// keeps it for the F ticks the frame stays in the window; only the rest of
// the model (from the TFM on) runs on the whole window.
//
// Proved from the graph alone, by tracking where each value carries the
// frame index: the images input's frame axis is the one before the camera
// axis (`[.., F, C, 3, H, W]`, the convention of etac/passes/TokenLayout.h).
// At a value the index is the middle factor of one axis (`[outer, F, inner]`
// in row-major order); Reshapes, Squeezes and the like map it by flat extents,
// Transposes by their permutation, Gathers and Slices of other axes keep it,
// and the ops that mix along some axes (Linear, MatMul, Conv, norms, softmax,
// reductions, Attention, Concat, Pad) keep it when it is not among those
// axes (Conv and Attention: only in the batch). An operand that does not
// carry it must be computed from constants and the same for every frame
// slot: broadcast over the frame axis, or a constant whose values repeat
// along it (a time embedding `E[f]` makes the op slot-dependent, so the
// prefix ends there). Block ops are in the prefix when their whole body is.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "etac/ir/Graph.h"

namespace etac {

// Where a value carries the frame index: axis `axis` of its static shape is
// `outer * frames * inner` and the index is the middle factor.
struct FrameFactor {
  int64_t axis = -1, outer = 1, inner = 1;
  bool operator==(const FrameFactor &o) const {
    return axis == o.axis && outer == o.outer && inner == o.inner;
  }
  bool operator!=(const FrameFactor &o) const { return !(*this == o); }
};

struct FramePrefix {
  const Value *images = nullptr;  // the images input
  int64_t imageAxis = -1;         // its frame axis
  int64_t frames = 0;             // F
  // Top-level ops computed per frame (Blocks whole), in graph order; no Constants.
  std::vector<const Op *> ops;
  // The frame factor of the images input and of every top-level prefix value.
  std::map<const Value *, FrameFactor> factors;
  // Prefix values read by ops outside the prefix or returned by the graph:
  // what a streaming runtime keeps per frame.
  std::vector<const Value *> cut;
  // The first op (in graph order, looking into blocks) that reads a
  // per-frame value but is not per frame: where the prefix ends.
  std::string endOp;   // "Add %tfm.Add_output_0 in Block tfm[1]"; empty if none
  std::string reason;  // why it is not per frame
  // Whether the end op's result depends on more than one frame (mixes
  // frames); false when it is per frame but not the same for every slot, or
  // reads a non-image input.
  bool endMixes = false;

  bool contains(const Op *op) const;
};

// The images input of `g` (float, rank >= 5, `[.., F, C, 3, H, W]`) and its
// frame-separable prefix. Throws etac::Error if `g` has no such input.
FramePrefix findFramePrefix(const Graph &g);

// FLOPs of the prefix's ops (block bodies included; all F frames) at `dims`,
// by the cost model's conventions (etac/passes/CostModel.h).
double framePrefixFlops(const FramePrefix &p, const SymbolBindings &dims);

}  // namespace etac

namespace etac {

// A block-free graph cut at its frame-separable prefix, for streaming: a
// per-frame graph that encodes the images of one tick, and the rest of the
// model, which reads a window of F such encodings in place of the images.
struct FrameSplit {
  // Input: the images input with its frame axis of size 1 (same name).
  // Outputs: one per cut value of the prefix, for that one frame.
  std::unique_ptr<Graph> frame;
  // Inputs: the model's other inputs, then one window per cut value (named
  // `<cut>.window`, the cut value of all F frames, oldest first); outputs:
  // the model's.
  std::unique_ptr<Graph> rest;
  struct Window {
    std::string frameOutput, restInput;
    FrameFactor factor;  // where the window stacks the frames
    // The window's elements as [pre][F][post]: frame f of it is one frame
    // output's [pre][post] (row-major).
    int64_t pre = 1, post = 1;
  };
  std::vector<Window> windows;
  int64_t frames = 0;
};

// Splits `g` (after inline-blocks) at findFramePrefix(g). Throws
// etac::Error if it has Blocks, no per-frame arithmetic, or a prefix op
// whose one-frame form does not type (naming it).
FrameSplit splitFramePrefix(const Graph &g);

// Copies one frame's encoding (`pre * post` elements of `elemSize` bytes)
// into slot `slot` of a window of `frames` slots (`pre * frames * post`).
void copyFrameIntoWindow(const void *frame, void *window, int64_t slot, int64_t frames, int64_t pre,
                         int64_t post, size_t elemSize);

}  // namespace etac
