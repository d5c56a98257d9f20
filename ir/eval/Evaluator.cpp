#include "etac/eval/Evaluator.h"

#include <cmath>
#include <limits>
#include <random>
#include <unordered_map>

#include "etac/ir/Error.h"
#include "etac/ir/OpRegistry.h"

namespace etac {

EvalKernelRegistry &EvalKernelRegistry::get() {
  static EvalKernelRegistry *registry = [] {
    auto *r = new EvalKernelRegistry();
#define ETAC_OP_FAMILY(F) register##F##Kernels(*r);
#include "etac/ir/Families.def"
#undef ETAC_OP_FAMILY
    return r;
  }();
  return *registry;
}

void EvalKernelRegistry::add(const std::string &op, EvalKernel k) {
  check(!kernels_.count(op), "internal: kernel for '", op, "' registered twice");
  kernels_[op] = std::move(k);
}

const EvalKernel *EvalKernelRegistry::find(const std::string &op) const {
  auto it = kernels_.find(op);
  return it == kernels_.end() ? nullptr : &it->second;
}

namespace {

bool isHalf(DType t) {
  return t == DType::F16 || t == DType::BF16;
}

// Kernels compute f16/bf16 in f32: widen the operands, narrow the results the
// op declares as half. Cast and CastLike convert between types themselves;
// an op with regions passes its operands to a body typed as they are.
std::vector<Tensor> runKernel(const EvalKernel &k, const Op &op, const std::vector<const Tensor *> &in) {
  bool anyHalf = false;
  for (const Tensor *t : in) anyHalf |= t && isHalf(t->dtype());
  for (const Value *v : op.outputs) anyHalf |= isHalf(v->type.dtype);
  if (!anyHalf || op.kind == "Cast" || op.kind == "CastLike" || !op.regions.empty()) return k(op, in);

  std::vector<Tensor> widened(in.size());
  std::vector<const Tensor *> args(in.size(), nullptr);
  for (size_t i = 0; i < in.size(); ++i) {
    if (!in[i]) continue;
    widened[i] = isHalf(in[i]->dtype()) ? in[i]->castTo(DType::F32) : *in[i];
    args[i] = &widened[i];
  }
  std::vector<Tensor> out = k(op, args);
  for (size_t i = 0; i < out.size() && i < op.outputs.size(); ++i)
    if (isHalf(op.outputs[i]->type.dtype) && out[i].dtype() == DType::F32)
      out[i] = out[i].castTo(op.outputs[i]->type.dtype);
  return out;
}

// Checks a computed tensor against its value's static type, binding symbols
// on first sight.
void checkAgainstType(const Value &v, const Tensor &t, SymbolBindings &syms, const std::string &who) {
  const TensorType &ty = v.type;
  auto mismatch = [&](const std::string &what) {
    fail(who, ": computed %", v.name, " as ", t.type().str(), " but its type is ", ty.str(), " (", what, ")");
  };
  if (t.dtype() != ty.dtype) mismatch("element type");
  if (!ty.ranked) return;
  if (t.rank() != ty.rank()) mismatch("rank");
  for (size_t i = 0; i < ty.rank(); ++i) {
    const Dim &d = ty.dims[i];
    if (d.isUnknown()) continue;
    if (auto s = d.asSymbol(); s && !syms.count(*s)) {
      syms[*s] = t.dim(i);
      continue;
    }
    if (auto val = d.evaluate(syms); val && *val != t.dim(i))
      mismatch("dim " + std::to_string(i) + " is " + std::to_string(t.dim(i)) + ", expected " +
               std::to_string(*val));
  }
}

}  // namespace

// A fused op without a kernel of its own: its parts (OpDef::decompose), each
// on the fused op's operands.
static std::vector<Tensor> evaluateDecomposed(const Op &op, const std::vector<OpPart> &parts,
                                              const std::vector<const Tensor *> &in) {
  std::vector<Tensor> out;
  for (size_t i = 0; i < parts.size(); ++i) {
    Value result = *op.output(i);
    Op part;
    part.kind = parts[i].kind;
    part.attrs = parts[i].attrs;
    part.outputs = {&result};
    std::vector<const Tensor *> args;
    for (int k : parts[i].operands) args.push_back(k < 0 ? nullptr : in.at(static_cast<size_t>(k)));
    out.push_back(evaluateOp(part, args).at(0));
  }
  return out;
}

std::vector<Tensor> evaluateOp(const Op &op, const std::vector<const Tensor *> &in) {
  const EvalKernel *k = EvalKernelRegistry::get().find(op.kind);
  if (!k) {
    std::vector<OpPart> parts = decompositionOf(op);
    if (!parts.empty()) return evaluateDecomposed(op, parts, in);
    fail("the reference evaluator has no kernel for op '", op.kind, "'");
  }
  std::vector<Tensor> out;
  try {
    out = runKernel(*k, op, in);
  } catch (const Error &e) {
    std::string msg = e.what();
    // Kernels usually name the op themselves; add it where they did not.
    if (msg.rfind(op.kind, 0) != 0) msg = op.describe() + ": " + msg;
    throw Error(msg);
  }
  check(out.size() == op.outputs.size(), "internal: kernel ", op.kind, " returned ", out.size(),
        " results for ", op.outputs.size(), " outputs");
  return out;
}

std::map<std::string, Tensor> evaluateGraph(const Graph &g, const std::map<std::string, Tensor> &inputs,
                                            const EvalOptions &opts) {
  std::unordered_map<const Value *, Tensor> env;
  SymbolBindings syms;
  for (const Value *v : g.inputs) {
    auto it = inputs.find(v->name);
    if (it == inputs.end()) fail("missing input '", v->name, "' (", v->type.str(), ")");
    checkAgainstType(*v, it->second, syms, "input '" + v->name + "'");
    env[v] = it->second;
  }
  for (const auto &[name, t] : inputs) {
    bool known = false;
    for (const Value *v : g.inputs) known |= v->name == name;
    check(known, "unknown input '", name, "'");
  }

  // Free each value after its last use so that whole models fit in memory.
  std::unordered_map<const Value *, size_t> lastUse;
  for (size_t i = 0; i < g.ops().size(); ++i)
    for (const Value *in : g.ops()[i]->inputs)
      if (in) lastUse[in] = i;
  for (const Value *v : g.outputs) lastUse[v] = SIZE_MAX;

  for (size_t i = 0; i < g.ops().size(); ++i) {
    const Op &op = *g.ops()[i];
    std::vector<const Tensor *> args;
    for (const Value *in : op.inputs) {
      if (!in) {
        args.push_back(nullptr);
        continue;
      }
      auto it = env.find(in);
      check(it != env.end(), op.describe(), ": operand %", in->name, " has no value");
      args.push_back(&it->second);
    }
    std::vector<Tensor> out = evaluateOp(op, args);
    for (size_t r = 0; r < out.size(); ++r) {
      if (opts.checkTypes) checkAgainstType(*op.outputs[r], out[r], syms, op.describe());
      env[op.outputs[r]] = std::move(out[r]);
    }
    for (const Value *in : op.inputs)
      if (in && lastUse[in] == i) env.erase(in);
    for (const Value *o : op.outputs)
      if (!lastUse.count(o)) env.erase(o);
  }
  std::map<std::string, Tensor> result;
  for (const Value *v : g.outputs) result[v->name] = env.at(v);
  return result;
}

std::map<std::string, Tensor> randomInputs(const Graph &g, const SymbolBindings &dims, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_int_distribution<int> small(0, 7);
  std::map<std::string, Tensor> inputs;
  for (const Value *v : g.inputs) {
    check(v->type.ranked, "input '", v->name, "' has an unranked type; random inputs need a shape");
    std::vector<int64_t> shape;
    for (const Dim &d : v->type.dims) {
      auto val = d.evaluate(dims);
      if (!val) {
        std::string missing = d.isUnknown() ? "?" : d.str();
        for (const auto &[sym, coeff] : d.terms())
          if (!dims.count(sym)) missing = sym;
        fail("input '", v->name, "' (", v->type.str(), ") needs a value for dim '", missing, "' (pass --dim ",
             missing, "=N)");
      }
      shape.push_back(*val);
    }
    Tensor t(v->type.dtype, shape);
    for (int64_t i = 0; i < t.numel(); ++i) {
      if (isFloat(t.dtype()))
        t.setDouble(i, normal(rng));
      else if (t.dtype() == DType::Bool)
        t.data<bool>()[i] = small(rng) & 1;
      else
        t.setDouble(i, small(rng));
    }
    inputs[v->name] = t;
  }
  return inputs;
}

double relativeError(const Tensor &a, const Tensor &b) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  if (a.dtype() != b.dtype() || a.shape() != b.shape()) return kInf;
  double maxDiff = 0, scale = 0;
  for (int64_t i = 0; i < b.numel(); ++i) {
    double x = a.getDouble(i), y = b.getDouble(i);
    if (std::isnan(x) && std::isnan(y)) continue;
    if (x == y) {
      scale = std::max(scale, std::isfinite(y) ? std::fabs(y) : 0.0);
      continue;
    }
    if (!std::isfinite(x) || !std::isfinite(y)) return kInf;
    maxDiff = std::max(maxDiff, std::fabs(x - y));
    scale = std::max(scale, std::fabs(y));
  }
  if (maxDiff == 0) return 0;
  return scale > 0 ? maxDiff / scale : kInf;
}

}  // namespace etac
