// `etac run --interpret --stream-frames DIR`: the streaming form of a model
// (etac/passes/FrameSeparable.h, FrameSplit) run tick by tick with the
// reference evaluator: each tick's images (DIR/*.npy in name order, the
// images input with a frame axis of 1) are encoded once into a ring of F
// slots, and the rest of the model runs on the window of the last F
// encodings, oldest first; before F frames have been pushed, the oldest
// pushed frame stands in for the missing ones (as a full run on a window
// that repeats the first frame).
#pragma once

#include <map>
#include <string>

#include "etac/ir/Graph.h"

namespace etac {

struct StreamRunOptions {
  std::string framesDir, outputDir;     // outputs: OUTPUT_DIR/tick_NNN/<name>.npy
  std::map<std::string, Tensor> feeds;  // the other inputs (the same at every tick)
  // Also run the whole graph on each tick's window of images and fail if
  // any output differs by more than `tolerance` (relative to its scale).
  bool check = false;
  double tolerance = 1e-6;
  // Also write each tick's window inputs of the rest and the new frame's
  // encodings (OUTPUT_DIR/tick_NNN/{window,frame}/<name>.npy), to feed the
  // compiled parts (etac compile --stream-part).
  bool dump = false;
};

// `g`: optimised, blocks inlined. Returns the exit status; throws etac::Error.
int runStreamInterpreted(const Graph &g, const StreamRunOptions &o);

}  // namespace etac
