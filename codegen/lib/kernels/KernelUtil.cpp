// Shared pieces of the kernel writers; see KernelUtil.h.
#include "KernelUtil.h"

#include "etac/ir/Error.h"
#include "etac/ir/Printer.h"

namespace etac::codegen::kernels {

Halide::Type halideType(DType t) {
  switch (t) {
    case DType::F32: return Halide::Float(32);
    case DType::F64: return Halide::Float(64);
    case DType::I64: return Halide::Int(64);
    case DType::I32: return Halide::Int(32);
    case DType::I8: return Halide::Int(8);
    case DType::U8: return Halide::UInt(8);
    case DType::Bool: return Halide::UInt(8);  // IR bools are one byte
    default: throw Error(std::string("kernels do not take element type ") + dtypeName(t));
  }
}

int vectorWidth(const Halide::Target &t) { return std::max(1, t.natural_vector_size(Halide::Float(32))); }

int64_t staticExtent(const TensorType &t, int64_t axis) {
  const Dim &d = t.dims.at(axis);
  return d.isConstant() ? d.value() : -1;
}

const Tensor *constantOperand(const Op &op, size_t i) {
  const Value *v = op.input(i);
  if (!v || !v->producer || v->producer->kind != "Constant") return nullptr;
  return &v->producer->getTensor("value");
}

void constrainDense(Halide::OutputImageParam p, const TensorType &t) {
  size_t r = t.rank();
  for (size_t a = 0; a < r; ++a) {
    int h = hdim(r, a);
    p.dim(h).set_min(0);
    if (int64_t e = staticExtent(t, a); e >= 0) p.dim(h).set_extent(static_cast<int>(e));
  }
  // Strides from the innermost out, so static shapes give constant strides.
  for (size_t h = 0; h < r; ++h)
    p.dim(h).set_stride(h == 0 ? Expr(1) : p.dim(h - 1).stride() * p.dim(h - 1).extent());
}

Builder::Builder(const Op &op, const KernelOptions &opts) : op(op), opts(opts) {
  for (size_t i = 0; i < op.inputs.size(); ++i) {
    const Value *v = op.input(i);
    if (!v) {
      params.emplace_back();
      continue;
    }
    if (!v->type.ranked) throw Error(op.describe() + ": operand " + std::to_string(i) + " has no known rank");
    ImageParam p(halideType(v->type.dtype), static_cast<int>(v->type.rank()), "in" + std::to_string(i));
    constrainDense(p, v->type);
    params.push_back(p);
  }
}

bool Builder::isConstant(size_t i) const { return constantOperand(op, i) != nullptr; }

std::vector<Var> Builder::vars(size_t rank) {
  std::vector<Var> v;
  for (size_t i = 0; i < rank; ++i) v.emplace_back("x" + std::to_string(i));
  return v;
}

void Builder::output(Func f) {
  const TensorType &t = outType(outputs.size());
  constrainDense(f.output_buffer(), t);
  outputs.push_back(f);
}

Kernel Builder::finish() {
  if (outputs.size() != op.outputs.size())
    throw Error(op.describe() + ": kernel defines " + std::to_string(outputs.size()) + " of " +
                std::to_string(op.outputs.size()) + " results");
  Kernel k;
  k.opKind = op.kind;
  k.schedule = schedule;
  // Same op kind, types, attributes, baked-in constant operands and target
  // family: same code.
  std::string key = op.kind + "(";
  for (size_t i = 0; i < op.inputs.size(); ++i) {
    key += i ? ", " : "";
    const Value *v = op.input(i);
    if (!v) {
      key += "_";
      continue;
    }
    key += v->type.str();
    if (const Tensor *c = constantOperand(op, i); c && c->numel() <= 16 && !isFloat(c->dtype()))
      for (int64_t e : c->toInts()) key += " " + std::to_string(e);
  }
  key += ") ->";
  for (const Value *v : op.outputs) key += " " + v->type.str();
  for (const auto &[name, a] : op.attrs) key += " " + name + "=" + printAttribute(a);
  static const char *families[] = {"avx2", "avx512", "neon", "generic"};
  // A packed operand changes the arguments the kernel takes.
  for (const PackedOperand &pk : packed) key += " in" + std::to_string(pk.operand) + ":" + pk.layout;
  key += std::string(" @") + families[static_cast<int>(family())];
  k.key = key;
  for (ImageParam &p : params)
    if (p.defined()) k.params.push_back(p), k.arguments.push_back(p);
  k.pipeline = Halide::Pipeline(outputs);
  k.packed = packed;
  return k;
}

}  // namespace etac::codegen::kernels
