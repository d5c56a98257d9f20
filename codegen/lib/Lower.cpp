// Lowering the graph to steps over buffers, and the lifetimes the memory
// plan needs. Nothing here generates code; Emit.cpp prints the program.
#include "Lower.h"

#include <algorithm>
#include <set>

#include "Fallback.h"
#include "etac/codegen/Codegen.h"
#include "etac/ir/Error.h"
#include "etac/ir/OpKinds.h"
#include "etac/runtime/Ilsa.h"
#include "etac/runtime/Weights.h"

namespace etac::codegen {

namespace {

constexpr uint64_t kWeightsHeader = rt::kWeightsHeaderBytes;  // runtime/.../Weights.h

}  // namespace

// The largest value a dim takes with every symbol in [1, max]: an affine
// expression is extreme at the corners, and all-1 / all-max are the corners
// that matter when the coefficients share a sign (as sequence lengths do).
int64_t maxDim(const Dim &d, const std::map<std::string, int64_t> &maxDims) {
  SymbolBindings lo, hi;
  for (const auto &[s, c] : d.terms()) {
    lo[s] = 1;
    hi[s] = maxDims.at(s);
  }
  return std::max<int64_t>({0, *d.evaluate(lo), *d.evaluate(hi)});
}

std::vector<std::pair<int64_t, int64_t>> shapeRange(const Program &p, int b) {
  const Buffer &buf = p.buffers[b];
  std::vector<std::pair<int64_t, int64_t>> range;
  if (buf.pack) {
    for (int64_t e : buf.packedShape) range.push_back({e, e});
    return range;
  }
  for (const Dim &d : buf.value->type.dims) {
    SymbolBindings lo, hi;
    for (const auto &[s, c] : d.terms()) {
      lo[s] = p.minDims.count(s) ? p.minDims.at(s) : 1;
      hi[s] = p.maxDims.at(s);
    }
    int64_t a = *d.evaluate(lo), z = *d.evaluate(hi);
    range.push_back({std::max<int64_t>(0, std::min(a, z)), std::max<int64_t>({0, a, z})});
  }
  return range;
}

bool hasFallback(const Op &op) {
  return fallbackFor(op) != nullptr;
}

Program lower(const Graph &g, const KernelOptions &kopts, const std::map<std::string, int64_t> &maxDims,
              const KernelProvider &kernels) {
  Program p;
  // Dynamic dims: the symbols of the inputs' types, each of which must appear
  // bare somewhere so run() can read it off an input shape.
  std::set<std::string> bare, all;
  for (const Value *v : g.inputs)
    for (const Dim &d : v->type.dims) {
      check(!d.isUnknown() && v->type.ranked, "input '", v->name, "' has an unknown dim (", v->type.str(),
            "); etac compile needs static or symbolic input shapes");
      if (auto s = d.asSymbol()) bare.insert(*s);
      for (const auto &[s, c] : d.terms()) all.insert(s);
    }
  for (const std::string &s : all)
    check(bare.count(s), "dynamic dim '", s,
          "' appears in no input shape on its own, so it cannot be read from the inputs");
  p.symbols.assign(bare.begin(), bare.end());
  for (const auto &[s, n] : maxDims) {
    check(
        bare.count(s), "--max-dim ", s, ": the model has no dynamic dim of that name",
        p.symbols.empty() ? std::string(" (it has none)") : " (dynamic dims: " + [&] {
          std::string r;
          for (const auto &x : p.symbols) r += (r.empty() ? "" : ", ") + x;
          return r;
        }() + ")");
    check(n >= 1, "--max-dim ", s, " must be positive");
  }
  for (const std::string &s : p.symbols) {
    p.maxDims[s] = maxDims.count(s) ? maxDims.at(s) : kDefaultMaxDim;
    p.minDims[s] = 1;
  }

  auto addBuffer = [&](const Value *v, Storage st) {
    check(v->type.ranked, "value %", v->name, " has no known rank; etac compile needs ranked shapes");
    Buffer b;
    b.value = v;
    b.storage = st;
    uint64_t n = dtypeSize(v->type.dtype);
    for (const Dim &d : v->type.dims) {
      check(!d.isUnknown(), "value %", v->name, " (", v->type.str(), ") has an unknown dim");
      if (d.terms().size() == 1 && d.terms().begin()->second > 0 && d.constantPart() < 0) {
        auto [sym, c] = *d.terms().begin();
        int64_t need = (-d.constantPart() + c - 1) / c;  // c*s + k >= 0
        if (p.minDims.count(sym)) p.minDims[sym] = std::max(p.minDims[sym], need);
      }
      for (const auto &[s, c] : d.terms())
        check(p.maxDims.count(s), "value %", v->name, " (", v->type.str(), ") uses dim '", s,
              "', which no input shape determines");
      n *= static_cast<uint64_t>(maxDim(d, p.maxDims));
    }
    b.maxBytes = n;
    p.bufferOf[v] = static_cast<int>(p.buffers.size());
    p.buffers.push_back(b);
    return static_cast<int>(p.buffers.size()) - 1;
  };
  auto rootOf = [&](int b) { return p.buffers[b].storage == Storage::View ? p.buffers[b].root : b; };
  // The buffer of an operand; constants become weights on first use.
  auto bufferFor = [&](const Value *v) {
    auto it = p.bufferOf.find(v);
    if (it != p.bufferOf.end()) return it->second;
    check(constantOf(v) != nullptr, "internal: value %", v->name, " is read before it is computed");
    int b = addBuffer(v, Storage::Weight);
    p.buffers[b].offset = kWeightsHeader + alignUp(p.weightBytes);
    p.weightBytes = alignUp(p.weightBytes) + constantOf(v)->nbytes();
    return b;
  };

  // A constant in a kernel's own layout: a weight of its own, shared by the
  // kernels that read the same constant the same way.
  std::map<std::pair<const Value *, std::string>, int> packedOf;
  auto packedBufferFor = [&](const Value *v, const PackedOperand &pk) {
    check(constantOf(v) != nullptr, "internal: packed operand %", v->name, " is not a constant");
    auto it = packedOf.find({v, pk.layout});
    if (it != packedOf.end()) return it->second;
    // The value's own buffer (if some op reads it unpacked) stays its buffer.
    auto own = p.bufferOf.find(v);
    std::optional<int> before = own == p.bufferOf.end() ? std::nullopt : std::optional<int>(own->second);
    int b = addBuffer(v, Storage::Weight);
    if (before)
      p.bufferOf[v] = *before;
    else
      p.bufferOf.erase(v);
    Buffer &buf = p.buffers[b];
    buf.packedShape = pk.shape;
    buf.pack = pk.pack;
    uint64_t bytes = dtypeSize(pk.dtype);  // f32, or bf16 for --precision bf16
    for (int64_t e : pk.shape) bytes *= uint64_t(e);
    buf.maxBytes = bytes;
    buf.offset = kWeightsHeader + alignUp(p.weightBytes);
    p.weightBytes = alignUp(p.weightBytes) + bytes;
    packedOf[{v, pk.layout}] = b;
    return b;
  };

  for (size_t i = 0; i < g.inputs.size(); ++i)
    p.buffers[addBuffer(g.inputs[i], Storage::Input)].input = int(i);

  // Ops without a kernel or fallback: "Kind %value: why", in graph order.
  std::vector<std::string> missing;
  std::map<std::string, int> kernelByKey;
  for (const auto &opPtr : g.ops()) {
    const Op &op = *opPtr;
    check(op.regions.empty(), "internal: ", op.describe(),
          " still has a body; inline blocks before lowering");
    if (op.kind == kind::Constant) continue;  // a weight when something reads it
    if (isView(op)) {
      int src = rootOf(bufferFor(op.input(0)));
      int b = addBuffer(op.output(0), Storage::View);
      p.buffers[b].root = src;
      ++p.views;
      continue;
    }
    Step s;
    s.op = &op;
    // A preferred fallback wins over a kernel (Fallback.h).
    const Fallback *fb = fallbackFor(op);
    std::optional<HalideKernel> k;
    std::string why;
    try {
      if (!(fb && fb->preferred)) k = kernels(op, kopts);
    } catch (const KernelUnsupported &e) {
      why = e.what();
    }
    if (k) {
      s.kind = StepKind::Kernel;
      auto [it, fresh] = kernelByKey.try_emplace(k->key, int(p.kernels.size()));
      if (fresh) {
        CompiledKernel ck;
        ck.fn = "etac_k" + std::to_string(p.kernels.size()) + "_" + op.kind;
        ck.kernel = std::move(*k);
        p.kernels.push_back(std::move(ck));
      }
      s.kernel = it->second;
      ++p.kernels[s.kernel].uses;
      const std::vector<PackedOperand> &packed = p.kernels[s.kernel].kernel.packed;
      for (size_t i = 0; i < op.inputs.size(); ++i) {
        const Value *v = op.inputs[i];
        const PackedOperand *pk = nullptr;
        for (const PackedOperand &x : packed)
          if (x.operand == i) pk = &x;
        s.operandBuffer.push_back(!v ? -1 : pk ? packedBufferFor(v, *pk) : bufferFor(v));
        if (v) s.inputs.push_back(s.operandBuffer.back());
      }
    } else if (fb) {
      s.kind = StepKind::Fallback;
      for (size_t i = 0; i < std::min(fb->dataOperands, op.inputs.size()); ++i)
        if (op.inputs[i]) s.inputs.push_back(bufferFor(op.inputs[i]));
      s.scratchBytes = fb->scratchBytes ? fb->scratchBytes(op, p.maxDims) : 0;
    } else {
      if (why.empty()) why = whyNoKernel(op, kopts);
      missing.push_back(op.describe() + ": " + (why.empty() ? "no kernel" : why));
      for (const Value *v : op.outputs) addBuffer(v, Storage::Arena);  // so later reads resolve
      continue;
    }
    for (const Value *v : op.outputs) s.outputs.push_back(addBuffer(v, Storage::Arena));
    p.steps.push_back(std::move(s));
  }
  if (!missing.empty()) {
    // One line: the first few ops (their results name the ONNX nodes), and why.
    std::string list;
    for (size_t i = 0; i < missing.size() && i < 4; ++i) list += (i ? "; " : "") + missing[i];
    if (missing.size() > 4) list += "; and " + std::to_string(missing.size() - 4) + " more";
    fail("no kernel or runtime fallback for ", missing.size(), " op", missing.size() == 1 ? "" : "s", ": ",
         list);
  }
  for (const Value *v : g.outputs) bufferFor(v);  // a returned constant is a weight

  // Lifetimes: from the writing step to the last step reading the buffer or
  // a view of it; returned buffers live to the end.
  for (size_t i = 0; i < p.steps.size(); ++i) {
    for (int b : p.steps[i].outputs) p.buffers[b].first = p.buffers[b].last = int(i);
    for (int b : p.steps[i].inputs) {
      Buffer &r = p.buffers[rootOf(b)];
      r.last = std::max(r.last, int(i));
    }
  }
  for (const Value *v : g.outputs) {
    Buffer &r = p.buffers[rootOf(p.bufferOf.at(v))];
    r.last = int(p.steps.size());
  }
  for (const std::string &s : p.symbols)
    check(p.minDims[s] <= p.maxDims[s], "--max-dim ", s, "=", p.maxDims[s],
          " is below the smallest value the model allows (", p.minDims[s], ")");
  std::vector<PlanBuffer> planned;
  for (size_t b = 0; b < p.buffers.size(); ++b)
    if (p.buffers[b].storage == Storage::Arena) {
      planned.push_back({p.buffers[b].maxBytes, p.buffers[b].first, p.buffers[b].last});
      p.arenaBuffers.push_back(int(b));
    }
  // Scratch memory of the steps that need it, after the buffers.
  std::vector<size_t> scratchSteps;
  for (size_t i = 0; i < p.steps.size(); ++i)
    if (p.steps[i].scratchBytes) {
      planned.push_back({p.steps[i].scratchBytes, int(i), int(i)});
      scratchSteps.push_back(i);
    }
  p.plan = planMemory(planned);
  for (size_t i = 0; i < p.arenaBuffers.size(); ++i) p.buffers[p.arenaBuffers[i]].offset = p.plan.offsets[i];
  for (size_t j = 0; j < scratchSteps.size(); ++j)
    p.steps[scratchSteps[j]].scratchOffset = p.plan.offsets[p.arenaBuffers.size() + j];
  return p;
}

}  // namespace etac::codegen
