// Runtime fallbacks: ops the generated library runs with a function of its
// runtime (runtime/include/etac/runtime/Fallbacks.h, Ilsa.h) instead of a
// Halide kernel. Each is registered once, by kind, with everything lowering
// and emission need: when it applies, which operands are buffers, its
// scratch memory, and the call it writes into run(). Lowering and the
// emitter ask this table; they keep no lists of kinds.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <ostream>
#include <string>
#include <vector>

#include "etac/ir/Graph.h"

namespace etac::codegen {

struct Step;

// What a fallback's emitter sees: the step, where to write, and how the
// generated code names a buffer.
struct FallbackCall {
  const Op &op;
  const Step &step;
  std::ostream &os;
  std::function<std::string(int)> ptr;  // the buffer's data pointer (void *)
  std::function<std::string(int)> rb;   // the buffer as an etac::rt::Buf
  std::string scratch;                  // the step's scratch memory (char *)
  int out = -1;                         // step.outputs[0], -1 if none
};

struct Fallback {
  // Whether this instance can be run so (null: every instance of the kind).
  std::function<bool(const Op &)> applies;
  // Chosen even where a kernel exists: Gather reads indices from the
  // caller's data, which the runtime checks and a kernel would clamp.
  bool preferred = false;
  // The first `dataOperands` operands are buffers the call reads; the rest
  // are constants read at compile time (Slice's starts/axes/steps).
  size_t dataOperands = SIZE_MAX;
  // Working memory at the maximum dims, planned in the arena (null: none).
  std::function<uint64_t(const Op &, const std::map<std::string, int64_t> &maxDims)> scratchBytes;
  // Writes the call (and its error handling) into run()'s body.
  std::function<void(FallbackCall &)> emit;
};

// The fallback registered for op's kind if it applies to op, else nullptr.
const Fallback *fallbackFor(const Op &op);

}  // namespace etac::codegen
