// Shared pieces of the kernel writers; see KernelUtil.h.
#include "KernelUtil.h"

#include <algorithm>
#include <iostream>
#include <mutex>
#include <numeric>
#include <set>
#include <thread>

#include "MatMul.h"
#include "StackAllocations.h"
#include "etac/ir/Error.h"
#include "etac/ir/OpKinds.h"
#include "etac/ir/Printer.h"
#include "etac/ir/Window.h"

namespace etac::codegen::kernels {

Halide::Type halideType(DType t) {
  switch (t) {
    case DType::F32:
      return Halide::Float(32);
    case DType::F64:
      return Halide::Float(64);
    case DType::F16:
      return Halide::Float(16);
    case DType::I64:
      return Halide::Int(64);
    case DType::I32:
      return Halide::Int(32);
    case DType::I16:
      return Halide::Int(16);
    case DType::U16:
      return Halide::UInt(16);
    case DType::U32:
      return Halide::UInt(32);
    case DType::U64:
      return Halide::UInt(64);
    case DType::I8:
      return Halide::Int(8);
    case DType::U8:
      return Halide::UInt(8);
    case DType::Bool:
      return Halide::UInt(8);  // IR bools are one byte
    default:
      throw Error(std::string("kernels do not take element type ") + dtypeName(t));
  }
}

int vectorWidth(const Halide::Target &t) {
  return std::max(1, t.natural_vector_size(Halide::Float(32)));
}

WindowGeometry windowGeometry(const Op &op, const TensorType &x, const std::vector<int64_t> &kernel) {
  size_t n = x.rank() - 2;
  std::vector<Dim> in(x.dims.begin() + 2, x.dims.end());
  std::string autoPad = op.getString("auto_pad", "NOTSET");
  if (autoPad == "SAME_UPPER" || autoPad == "SAME_LOWER")
    for (const Dim &d : in)
      if (!d.isConstant()) throw KernelUnsupported("auto_pad " + autoPad + " needs static spatial dims");
  WindowGeometry g;
  ops::windowOutputDims(op, in, kernel, &g.pads);
  g.strides = op.getInts("strides", std::vector<int64_t>(n, 1));
  g.dilations = op.getInts("dilations", std::vector<int64_t>(n, 1));
  return g;
}

int64_t staticExtent(const TensorType &t, int64_t axis) {
  const Dim &d = t.dims.at(axis);
  return d.isConstant() ? d.value() : -1;
}

const Tensor *constantOperand(const Op &op, size_t i) {
  return constantOf(op.input(i));
}

Expr checkedIndex(const Op &op, Expr raw, Expr n) {
  Expr i = Halide::cast<int64_t>(raw), n64 = Halide::cast<int64_t>(n);
  Expr ok = i >= -n64 && i < n64;
  Expr wrapped = Halide::select(i < 0, i + n64, i);
  std::string where = op.kind + " %" + op.output(0)->name + ": index";
  Expr checked = Halide::require(ok, wrapped, where, i, "is out of range for a dim of", n64);
  return Halide::cast<int>(Halide::clamp(checked, Halide::cast<int64_t>(0), n64 - 1));
}

void requireIndicesFit(const Op &op, size_t indices, int64_t axis) {
  const TensorType &x = op.input(0)->type, &ix = op.input(indices)->type;
  for (size_t a = 0; a < x.rank() && a < ix.rank(); ++a) {
    if (static_cast<int64_t>(a) == axis || ix.dims[a] == x.dims[a]) continue;
    if (!ix.dims[a].isConstant() || !x.dims[a].isConstant() || ix.dims[a].value() > x.dims[a].value())
      throw KernelUnsupported("indices " + ix.str() + " do not provably fit data " + x.str() + " off axis " +
                              std::to_string(axis));
  }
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

namespace {

// Same op kind, types, attributes, baked-in constant operands, packed
// layouts and target family: same code.
std::string kernelKey(const Op &op, TargetFamily family, const std::vector<PackedOperand> &packed) {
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
  for (const PackedOperand &pk : packed) key += " in" + std::to_string(pk.operand) + ":" + pk.layout;
  key += std::string(" @") + families[static_cast<int>(family)];
  return key;
}

std::string joinInts(const std::vector<int> &v) {
  std::string s;
  for (int x : v) s += (s.empty() ? "" : ", ") + std::to_string(x);
  return s;
}

}  // namespace

std::vector<int> dividing(int64_t n, const std::vector<int> &values) {
  std::vector<int> r;
  for (int v : values)
    if (v > 0 && n % v == 0) r.push_back(v);
  return r;
}

int64_t l1SetsOfRows(int64_t strideBytes) {
  return strideBytes % 64 ? 64 : 64 / std::gcd(strideBytes / 64, int64_t(64));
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
  key = kernelKey(op, family(), {});
  if (opts.schedules)
    if (auto it = opts.schedules->kernels.find(key); it != opts.schedules->kernels.end()) tuned = &it->second;
  if (!opts.manual)
    autoscheduler = tuned && !tuned->autoscheduler.empty() ? tuned->autoscheduler : opts.autoscheduler;
}

int Builder::knob(const std::string &name, int def, std::vector<int> candidates) {
  candidates.push_back(def);
  std::sort(candidates.begin(), candidates.end());
  candidates.erase(std::unique(candidates.begin(), candidates.end()), candidates.end());
  int value = def;
  if (tuned)
    if (auto it = tuned->knobs.find(name); it != tuned->knobs.end()) {
      if (std::find(candidates.begin(), candidates.end(), it->second) == candidates.end())
        throw Error(opts.schedules->path + ": kernel '" + key + "': knob '" + name + "' = " +
                    std::to_string(it->second) + " is not one of its values (" + joinInts(candidates) + ")");
      value = it->second;
    }
  for (const Knob &k : knobs)
    if (k.name == name) throw Error(op.describe() + ": kernel reads knob '" + name + "' twice");
  knobs.push_back({name, value, def, candidates});
  return value;
}

bool Builder::isConstant(size_t i) const {
  return constantOperand(op, i) != nullptr;
}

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

namespace {

// Halide's registered names of the autoscheduler plugins, by etac's names.
const char *halideAutoschedulerName(const std::string &name) {
  if (name == "adams2019") return "Adams2019";
  if (name == "mullapudi2016") return "Mullapudi2016";
  if (name == "li2018") return "Li2018";
  throw Error("unknown autoscheduler '" + name + "' (adams2019, mullapudi2016, li2018)");
}

// Loads the plugin once per process: from $ETAC_HALIDE_PLUGIN_DIR, else the
// Debian package's folder, else by library name (the loader's search path).
void loadAutoscheduler(const std::string &name) {
  static std::mutex mu;
  static std::set<std::string> loaded;
  std::lock_guard<std::mutex> lock(mu);
  if (loaded.count(name)) return;
  std::string lib = "libautoschedule_" + name + ".so";
  std::vector<std::string> tries;
  if (const char *dir = std::getenv("ETAC_HALIDE_PLUGIN_DIR")) tries.push_back(std::string(dir) + "/" + lib);
  tries.push_back("/usr/lib/x86_64-linux-gnu/halide14/" + lib);
  tries.push_back("/usr/lib/aarch64-linux-gnu/halide14/" + lib);
  std::string chosen = "autoschedule_" + name;
  for (const std::string &t : tries)
    if (FILE *f = std::fopen(t.c_str(), "rb")) {
      std::fclose(f);
      chosen = t;
      break;
    }
  try {
    Halide::load_plugin(chosen);
  } catch (const Halide::Error &e) {
    throw Error("cannot load the " + name + " autoscheduler (" + lib +
                "; set ETAC_HALIDE_PLUGIN_DIR): " + e.what());
  }
  loaded.insert(name);
}

// Estimates of a buffer of IR type `t`: min 0, extent at the estimate dims.
Halide::Region estimates(const TensorType &t, const KernelOptions &opts) {
  Halide::Region r;
  for (size_t h = 0; h < t.rank(); ++h) {
    const Dim &d = t.dims[hdim(t.rank(), h)];
    int64_t e = 1;
    if (d.isConstant()) {
      e = d.value();
    } else {
      SymbolBindings b;
      for (const auto &[sym, coeff] : d.terms()) {
        auto it = opts.estimateDims.find(sym);
        b[sym] = it != opts.estimateDims.end() ? it->second : kEstimateDim;
      }
      e = d.evaluate(b).value_or(kEstimateDim);
    }
    r.emplace_back(0, static_cast<int>(std::max<int64_t>(1, e)));
  }
  return r;
}

}  // namespace

int machineThreads(const KernelOptions &opts) {
  return opts.parallelism > 0 ? opts.parallelism
                              : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
}

HalideKernel Builder::finish() {
  if (outputs.size() != op.outputs.size())
    throw Error(op.describe() + ": kernel defines " + std::to_string(outputs.size()) + " of " +
                std::to_string(op.outputs.size()) + " results");
  HalideKernel k;
  k.opKind = op.kind;
  k.schedule = schedule;
  k.scheduleKey = key;
  // A packed operand changes the arguments the kernel takes.
  k.key = kernelKey(op, family(), packed);
  if (!keyNote.empty()) k.key += " " + keyNote;
  for (ImageParam &p : params)
    if (p.defined()) k.params.push_back(p), k.arguments.push_back(p);
  k.pipeline = Halide::Pipeline(outputs);
  // Before any other custom pass (the scratch bound's capture among them):
  // fixed-size temporaries go on the stack, not through halide_malloc.
  k.pipeline.add_custom_lowering_pass(makeConstantExtentsPass());
  if (bf16DotProducts) k.pipeline.add_custom_lowering_pass(makeBf16BroadcastPass());
  k.packed = packed;
  k.knobs = knobs;
  if (tuned && autoscheduler.empty()) {
    // A knob the entry sets but the kernel does not read is stale: say so
    // rather than silently compiling something else than was tuned.
    for (const auto &[name, value] : tuned->knobs) {
      bool read = false;
      for (const Knob &kn : knobs) read = read || kn.name == name;
      if (!read) {
        std::string names;
        for (const Knob &kn : knobs) names += (names.empty() ? "" : ", ") + kn.name;
        throw Error(opts.schedules->path + ": kernel '" + key + "' has no knob '" + name +
                    "' (its knobs: " + (names.empty() ? std::string("none") : names) + ")");
      }
    }
  }
  k.tuned = tuned != nullptr;
  if (!autoscheduler.empty()) {
    const char *halideName = halideAutoschedulerName(autoscheduler);
    loadAutoscheduler(autoscheduler);
    for (size_t i = 0; i < params.size(); ++i) {
      if (!params[i].defined()) continue;
      Halide::Region r = estimates(inType(i), opts);
      for (const PackedOperand &pk : packed)  // a packed layout: its own (static) shape
        if (pk.operand == i) {
          r.clear();
          for (size_t d = pk.shape.size(); d-- > 0;) r.emplace_back(0, static_cast<int>(pk.shape[d]));
        }
      params[i].set_estimates(r);
    }
    for (size_t i = 0; i < outputs.size(); ++i) outputs[i].set_estimates(estimates(outType(i), opts));
    int par = machineThreads(opts);
    // Parallelism, last-level cache, and the cost of a load vs. an op (Halide's default balance).
    Halide::MachineParams machine(par, 16 * 1024 * 1024, 40);
    try {
      k.pipeline.auto_schedule(halideName, opts.target, machine);
    } catch (const Halide::Error &e) {
      throw AutoscheduleError(e.what());
    }
    k.autoscheduler = autoscheduler;
    k.schedule = autoscheduler + " autoscheduler";
  }
  return k;
}

}  // namespace etac::codegen::kernels
