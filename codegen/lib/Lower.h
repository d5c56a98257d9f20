// Lowering: the ops of an optimised, block-free graph as a flat program of
// steps over buffers. Each IR value that holds data is a buffer living in the
// caller's input, the weights, the arena, or aliasing another buffer (a view:
// Reshape and friends move no data). Each op that computes is a step: a call
// of a Halide kernel (deduplicated by HalideKernel::key) or of a runtime fallback.
#pragma once

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "etac/codegen/Kernel.h"
#include "etac/codegen/MemoryPlan.h"
#include "etac/ir/Graph.h"

namespace etac::codegen {

enum class Storage { Input, Weight, Arena, View };

struct Buffer {
  const Value *value = nullptr;
  Storage storage = Storage::Arena;
  int root = -1;            // View: the buffer whose bytes it aliases (never a view)
  int input = -1;           // Input: index among the graph inputs
  uint64_t offset = 0;      // Weight: in weights.bin; Arena: from the plan
  uint64_t maxBytes = 0;    // at the maximum of every dynamic dim
  int first = 0, last = 0;  // Arena: lifetime in steps
  // Weight packed for a kernel (PackedOperand): its shape and how its bytes
  // are made from the constant; empty: the constant as it is.
  std::vector<int64_t> packedShape;
  std::function<Tensor(const Tensor &)> pack;
  int rank() const { return pack ? int(packedShape.size()) : int(value->type.rank()); }
};

enum class StepKind { Kernel, Fallback };

struct Step {
  const Op *op = nullptr;
  StepKind kind = StepKind::Kernel;
  int kernel = -1;                 // Kernel: index into Program::kernels
  std::vector<int> inputs;         // buffers read (kernels: every present operand)
  std::vector<int> operandBuffer;  // Kernel: per operand of the op, its buffer (-1: absent)
  std::vector<int> outputs;        // buffers written
  uint64_t scratchBytes = 0;       // Fallback: working memory in the arena (ILSA), live during the step
  uint64_t scratchOffset = 0;
};

struct CompiledKernel {
  HalideKernel kernel;
  std::string fn;                      // C symbol of the compiled pipeline
  std::vector<Halide::Type> argTypes;  // per call argument: inputs, then outputs
  std::vector<size_t> operands;        // the op's operand passed as each input argument
  int uses = 0;
};

struct Program {
  std::vector<Buffer> buffers;
  std::map<const Value *, int> bufferOf;
  std::vector<Step> steps;
  std::vector<CompiledKernel> kernels;
  std::vector<std::string> symbols;  // dynamic dims, bound from the input shapes
  std::map<std::string, int64_t> maxDims;
  // The smallest value of each dynamic dim for which no shape has a negative
  // dim (text_len-17 needs text_len >= 17); run() refuses smaller ones.
  std::map<std::string, int64_t> minDims;
  MemoryPlan plan;
  std::vector<int> arenaBuffers;  // plan index -> buffer
  uint64_t weightBytes = 0;       // payload of weights.bin after its header
  size_t views = 0;
  // The most scratch (Halide's heap temporaries) one thread needs at the
  // maximum dims, over every kernel call (ScratchBound.h); set when the
  // kernels are compiled. unboundedScratch: kernels whose need has no bound.
  uint64_t threadScratchBytes = 0;
  std::vector<std::string> unboundedScratch;
};

// The largest value `d` takes with every symbol in [1, its maximum].
int64_t maxDim(const Dim &d, const std::map<std::string, int64_t> &maxDims);
// The [smallest, largest] extent of each of buffer b's dims (IR order) over
// the legal values of the dynamic dims.
std::vector<std::pair<int64_t, int64_t>> shapeRange(const Program &p, int b);

// The op kinds the runtime implements without a kernel (Fallbacks.h).
bool hasFallback(const Op &op);

// Lowers `g` (no Block ops). Throws etac::Error listing every op kind that has
// neither a kernel nor a fallback, or naming a value whose shape is not
// static or symbolic over the inputs' dims.
using KernelProvider = std::function<std::optional<HalideKernel>(const Op &, const KernelOptions &)>;
Program lower(const Graph &g, const KernelOptions &kopts, const std::map<std::string, int64_t> &maxDims,
              const KernelProvider &kernels = makeKernel);

// What compile does before lowering: inline Block ops, split ILSAAttention
// into its Attention kernel and runtime scoring: the lowering-preparation
// passes (passes/lib/PrepareLowering.cpp).
void prepareForLowering(Graph &g);

}  // namespace etac::codegen
