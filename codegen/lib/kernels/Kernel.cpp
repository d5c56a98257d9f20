// makeKernel: dispatch from an op to the kernel family that writes its Halide
// pipeline, through one table from op kind to writer (Kernels.h): each family
// file registers the kinds it handles.
#include "etac/codegen/Kernel.h"

#include <iostream>

#include "Kernels.h"
#include "etac/ir/OpKinds.h"
#include "etac/ir/OpRegistry.h"

namespace etac::codegen {

TargetFamily targetFamily(const Halide::Target &t) {
  if (t.arch == Halide::Target::X86)
    return t.has_feature(Halide::Target::AVX512_Skylake) ? TargetFamily::X86Avx512
           : t.has_feature(Halide::Target::AVX2)         ? TargetFamily::X86Avx2
                                                         : TargetFamily::Generic;
  if (t.arch == Halide::Target::ARM && t.bits == 64) return TargetFamily::Arm64Neon;
  return TargetFamily::Generic;
}

int64_t assumedL2Bytes(TargetFamily f) {
  switch (f) {
    case TargetFamily::X86Avx512:
      return 2 << 20;
    case TargetFamily::X86Avx2:
    case TargetFamily::Arm64Neon:
      return 1 << 20;
    case TargetFamily::Generic:
      break;
  }
  return 512 << 10;
}

const char *precisionName(Precision p) {
  return p == Precision::BF16 ? "bf16" : "fp32";
}

bool hasBf16DotProduct(const Halide::Target &t) {
  return t.arch == Halide::Target::X86 && t.has_feature(Halide::Target::AVX512_SapphireRapids);
}

bool isView(const Op &op) {
  return opHas(op, kView);
}

namespace {

using namespace kernels;

template <HalideKernel (*F)(Builder &)>
std::optional<HalideKernel> always(Builder &b) {
  return F(b);
}

// The fast kernel for the last axis with one f32 result; the general one
// (Reduce.cpp, registered first under the same kind) otherwise.
std::optional<HalideKernel> (*generalLayerNorm)(Builder &) = nullptr;
std::optional<HalideKernel> layerNorm(Builder &b) {
  int64_t axis = b.op.getInt("axis", -1), r = static_cast<int64_t>(b.inType(0).rank());
  bool last = axis == -1 || axis == r - 1;
  if (b.op.outputs.size() == 1 && last && b.inType(0).dtype == DType::F32) return layerNormKernel(b);
  return generalLayerNorm(b);
}

// The 2-D group-1 kernel where it applies (Conv.cpp), the general one
// (ConvGeneral.cpp: any rank, any group) otherwise.
std::optional<HalideKernel> conv(Builder &b) {
  if (b.inType(0).rank() == 4 && b.op.getInt("group", 1) == 1) return convKernel(b);
  return convGeneralKernel(b);
}

const KernelTable &table() {
  static const KernelTable t = [] {
    KernelTable t;
    addElementwiseKernels(t);
    addReduceKernels(t);
    addBatchMatMulKernels(t);
    addMovementKernels(t);
    addPoolKernels(t);
    addMomentKernels(t);
    addScatterKernels(t);
    addTopKKernels(t);
    addRopeKernels(t);
    t["Linear"] = {always<linearKernel>, true};
    t["SwiGLU"] = {always<swiGluKernel>, true};
    t["Attention"] = {always<attentionKernel>, true};
    t["RMSNorm"] = {always<rmsNormKernel>, true};
    generalLayerNorm = t.at("LayerNormalization").write;
    t["LayerNormalization"] = {layerNorm};
    t["Conv"] = {conv, true};
    t["Transpose"] = {always<transposeKernel>};
    t["Concat"] = {always<concatKernel>};
    t["Slice"] = {sliceKernel};
    t["Gather"] = {always<gatherKernel>};
    t["GatherND"] = {gatherNdKernel};
    t["Positions"] = {always<positionsKernel>};
    // Every kind here must be an op (a kernel for a misspelt or undefined
    // kind fails at startup instead of never being called).
    for (const auto &entry : t) OpRegistry::get().at(entry.first);
    return t;
  }();
  return t;
}

// The element types the kernels take: f32 everywhere, f64 and the integer
// and bool types in the generic families; f16 in the elementwise ones that
// say so (KernelEntry::half); bf16 nowhere (the generated glue passes
// 16-bit floats to Halide as IEEE halves).
std::string typeProblem(const Op &op, const KernelEntry &e) {
  auto bad = [&](const Value *v) -> std::string {
    if (!v) return "";
    if (!v->type.ranked) return "%" + v->name + " has no known rank";
    DType t = v->type.dtype;
    if ((t == DType::F16 && !e.half) || t == DType::BF16 || (e.f32Only && isFloat(t) && t != DType::F32))
      return std::string("element type ") + dtypeName(t) + " is not supported";
    try {
      kernels::halideType(t);
    } catch (const Error &) {
      return std::string("element type ") + dtypeName(t) + " is not supported";
    }
    return "";
  };
  for (const Value *v : op.inputs)
    if (std::string w = bad(v); !w.empty()) return w;
  for (const Value *v : op.outputs)
    if (std::string w = bad(v); !w.empty()) return w;
  return "";
}

std::optional<HalideKernel> buildKernel(const Op &op, const KernelOptions &opts) {
  if (isView(op) || op.kind == kind::Constant) return std::nullopt;
  auto it = table().find(op.kind);
  if (it == table().end() || !typeProblem(op, it->second).empty()) return std::nullopt;
  Builder b(op, opts);
  return it->second.write(b);
}

}  // namespace

std::vector<std::string> kernelKinds() {
  std::vector<std::string> r;
  for (const auto &[k, e] : table()) r.push_back(k);
  return r;
}

std::string whyNoKernel(const Op &op, const KernelOptions &opts) {
  auto it = table().find(op.kind);
  if (it == table().end()) return "no kernel for this op kind";
  if (std::string w = typeProblem(op, it->second); !w.empty()) return w;
  try {
    if (!makeKernel(op, opts)) return "its kernel does not handle this instance";
  } catch (const KernelUnsupported &e) {
    return e.what();
  }
  return "";
}

std::optional<HalideKernel> makeManualKernel(const Op &op, const KernelOptions &opts) {
  KernelOptions manual = opts;
  manual.manual = true;
  return buildKernel(op, manual);
}

std::optional<HalideKernel> makeKernel(const Op &op, const KernelOptions &opts) {
  try {
    return buildKernel(op, opts);
  } catch (const kernels::AutoscheduleError &e) {
    // Only the autoscheduler's failures fall back; a kernel writer's own
    // Halide errors are bugs and stay errors.
    std::optional<HalideKernel> k = makeManualKernel(op, opts);
    std::string msg = e.what();
    if (size_t nl = msg.find('\n'); nl != std::string::npos) msg = msg.substr(0, nl);
    std::cerr << "etac: warning: the autoscheduler failed on kernel " << (k ? k->key : op.kind) << " (" << msg
              << "); using its default schedule\n";
    return k;
  }
}

}  // namespace etac::codegen
