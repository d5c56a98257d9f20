// tuneModel: time candidate knob settings of every distinct kernel of a
// graph with Halide's JIT; see Tune.h.
#include "etac/codegen/Tune.h"

#include <algorithm>
#include <chrono>
#include <cstring>
#include <iomanip>
#include <iostream>
#include <random>
#include <set>
#include <sstream>

#include "Fallback.h"
#include "KernelObject.h"
#include "Lower.h"
#include "etac/ir/Error.h"
#include "etac/passes/CostModel.h"
#include "kernels/KernelUtil.h"

namespace etac::codegen {

namespace {

using Clock = std::chrono::steady_clock;

double since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// A timing is "better" only past the noise of a shared machine.
constexpr double kMargin = 0.98;

// Random contents: floats in [-1, 1], integers (positions, indices) zero,
// which every kernel accepts; the values do not change a kernel's time.
Halide::Buffer<> randomBuffer(const TensorType &t, const SymbolBindings &dims, std::mt19937 &rng,
                              const std::string &what) {
  std::vector<int> shape;
  for (size_t h = 0; h < t.rank(); ++h) {
    std::optional<int64_t> e = t.dims[kernels::hdim(t.rank(), h)].evaluate(dims);
    if (!e || *e < 0 || *e > (1 << 30))
      fail(what, " has shape ", t.str(), " with no size at the tuning dims");
    shape.push_back(static_cast<int>(*e));
  }
  Halide::Buffer<> b(kernels::halideType(t.dtype), shape);
  size_t n = b.number_of_elements();
  if (t.dtype == DType::F32) {
    std::uniform_real_distribution<float> u(-1.f, 1.f);
    float *p = static_cast<float *>(b.data());
    for (size_t i = 0; i < n; ++i) p[i] = u(rng);
  } else {
    std::memset(b.data(), 0, n * b.type().bytes());
  }
  return b;
}

// The buffers one call of a kernel reads and writes, at the tuning dims.
struct Buffers {
  std::map<size_t, Halide::Buffer<>> operands;     // by operand index
  std::map<std::string, Halide::Buffer<>> packed;  // by operand and layout
  std::vector<Halide::Buffer<>> outputs;
  std::mt19937 rng{99};
};

Buffers makeBuffers(const Op &op, const SymbolBindings &dims, std::mt19937 &rng) {
  Buffers b;
  for (size_t i = 0; i < op.inputs.size(); ++i)
    if (op.input(i))
      b.operands[i] =
          randomBuffer(op.input(i)->type, dims, rng, op.describe() + " operand " + std::to_string(i));
  for (const Value *v : op.outputs) b.outputs.push_back(randomBuffer(v->type, dims, rng, "%" + v->name));
  return b;
}

// Binds the kernel's params (named in<i>: operand i) to the buffers; a
// packed operand (its layout follows the knobs) gets a random buffer of its
// packed shape, made once per layout.
void bind(HalideKernel &k, Buffers &b) {
  for (Halide::ImageParam &p : k.params) {
    size_t i = std::strtoul(p.name().c_str() + 2, nullptr, 10);
    const PackedOperand *pk = nullptr;
    for (const PackedOperand &q : k.packed)
      if (q.operand == i) pk = &q;
    if (!pk) {
      p.set(b.operands.at(i));
      continue;
    }
    std::string id = std::to_string(i) + ":" + pk->layout;
    auto it = b.packed.find(id);
    if (it == b.packed.end()) {
      std::vector<Dim> dims(pk->shape.begin(), pk->shape.end());
      TensorType t(DType::F32, dims);
      it = b.packed.emplace(id, randomBuffer(t, {}, b.rng, "packed operand " + id)).first;
    }
    p.set(it->second);
  }
}

// The fastest of several runs of a compiled kernel, in ms (the minimum is
// the least disturbed by other work on the machine), after a warm-up.
double timeRuns(HalideKernel &k, Buffers &b, const Halide::Target &t, double maxSeconds) {
  bind(k, b);
  Halide::Realization rz(b.outputs);
  k.pipeline.realize(rz, t);  // warm-up (and the JIT compile, if not done)
  double best = 1e30;
  Clock::time_point start = Clock::now();
  for (int runs = 0; runs < 20; ++runs) {
    Clock::time_point t0 = Clock::now();
    k.pipeline.realize(rz, t);
    best = std::min(best, since(t0) * 1e3);
    if (runs >= 2 && since(start) > maxSeconds) break;
  }
  return best;
}

std::string knobText(const std::vector<Knob> &knobs) {
  std::string s;
  for (const Knob &k : knobs) s += (s.empty() ? "" : ",") + k.name + "=" + std::to_string(k.value);
  return s.empty() ? "no knobs" : s;
}

std::string shortKey(const std::string &key) {
  return key.size() <= 90 ? key : key.substr(0, 87) + "...";
}

struct Group {
  const Op *op = nullptr;
  HalideKernel def;
  int calls = 0;
  double flops = 0, cost = 0;
};

}  // namespace

void checkRunnableHere(const Halide::Target &t, const std::string &spelling) {
  Halide::Target host = Halide::get_host_target();
  auto tokens = [](const Halide::Target &x) {
    std::vector<std::string> r;
    std::stringstream ss(x.to_string());
    for (std::string tok; std::getline(ss, tok, '-');) r.push_back(tok);
    return r;
  };
  std::vector<std::string> want = tokens(t), have = tokens(host);
  // Features that do not need the CPU to have something.
  static const std::set<std::string> benign = {"no_runtime", "no_asserts",    "no_bounds_query",
                                               "debug",      "jit",           "strict_float",
                                               "profile",    "large_buffers", "user_context"};
  std::string missing;
  if (t.arch != host.arch || t.bits != host.bits || t.os != host.os) missing = "another architecture or OS";
  for (size_t i = 3; missing.empty() && i < want.size(); ++i)
    if (!benign.count(want[i]) && std::find(have.begin(), have.end(), want[i]) == have.end())
      missing = "feature " + want[i] + " missing";
  if (!missing.empty())
    fail("--target '", spelling, "' (", t.to_string(), ") cannot run on this machine (", host.to_string(),
         ": ", missing,
         "); tuning times kernels here, so tune on a machine of the target (or use --target host)");
}

TuneResult tuneModel(Graph &g, const TuneOptions &opts) {
  Clock::time_point start = Clock::now();
  Halide::Target target = parseTargetSpec(opts.target);
  checkRunnableHere(target, opts.target);
  prepareForLowering(g);

  TuneResult r;
  r.target = target.to_string();
  SymbolBindings dims(opts.dims.begin(), opts.dims.end());
  for (const Value *v : g.inputs)
    for (const Dim &d : v->type.dims)
      for (const auto &[sym, coeff] : d.terms()) dims.emplace(sym, kEstimateDim);
  r.dims = {dims.begin(), dims.end()};

  KernelOptions base;
  base.target = target;
  // The kernels are timed JIT-compiled, where Halide picks LLVM's CPU itself
  // (sapphirerapids for avx512_sapphirerapids, with AVX512-FP16): time them
  // without that feature, which no fp32 schedule needs (KernelObject.h).
  const Halide::Target jit = jitTarget(target);
  base.estimateDims = r.dims;
  // The distinct kernels as lowering makes them (Gather with a fallback goes
  // to the runtime), with their calls and FLOPs at the dims.
  std::vector<Group> groups;
  std::map<std::string, size_t> byKey;
  for (const auto &op : g.ops()) {
    if (const Fallback *fb = fallbackFor(*op); fb && fb->preferred) continue;
    std::optional<HalideKernel> k = makeKernel(*op, base);
    if (!k) continue;
    OpCost c;
    double flops = opCost(*op, dims, c) ? c.flops : 0;
    // Data movement has no FLOPs: order it by the elements it writes.
    double elements = 0;
    for (const Value *v : op->outputs) {
      double n = 1;
      for (const Dim &d : v->type.dims) n *= static_cast<double>(d.evaluate(dims).value_or(1));
      elements += n;
    }
    // By the database's key: kernels whose code differs only by what the op
    // does not show (Builder::keyNote, e.g. a norm's unit scale) read the
    // same entry, so they are tuned as one.
    auto [it, fresh] = byKey.try_emplace(k->scheduleKey, groups.size());
    if (fresh) groups.push_back({op.get(), std::move(*k), 0, 0, 0});
    Group &gr = groups[it->second];
    ++gr.calls;
    gr.flops += flops;
    gr.cost += flops + elements;
  }
  r.totalKernels = groups.size();
  std::stable_sort(groups.begin(), groups.end(),
                   [](const Group &a, const Group &b) { return a.cost > b.cost; });

  // Kernels without knobs have nothing to try (unless an autoscheduler is
  // compared): they keep their defaults and are not listed.
  if (opts.autoscheduler.empty()) {
    auto none = std::stable_partition(groups.begin(), groups.end(),
                                      [](const Group &g) { return !g.def.knobs.empty(); });
    r.withoutKnobs = static_cast<size_t>(groups.end() - none);
    groups.erase(none, groups.end());
  }
  double remainingCost = 0;
  for (const Group &gr : groups) remainingCost += gr.cost;

  std::mt19937 rng(1234);
  for (size_t gi = 0; gi < groups.size(); ++gi) {
    Group &gr = groups[gi];
    double left = opts.budgetSeconds - since(start);
    if (left <= 0) {
      r.untried = groups.size() - gi;
      break;
    }
    // This kernel's share of what is left: by cost, and at least half an
    // even share so that cheap kernels get a few trials too; half as much
    // again, because most small kernels run out of candidates before their
    // share (on bench a plain share left a quarter of the budget unused).
    double share =
        std::max(remainingCost > 0 ? gr.cost / remainingCost : 0, 0.5 / double(groups.size() - gi));
    double slice = std::min(left, 1.5 * left * share);
    remainingCost -= gr.cost;
    Clock::time_point kstart = Clock::now();
    double perTrial = std::clamp(slice / 20, 0.05, 0.3);

    TunedKernel tk;
    tk.key = gr.def.scheduleKey;
    tk.op = gr.op->kind;
    tk.calls = gr.calls;
    tk.flops = gr.flops;
    Buffers bufs = makeBuffers(*gr.op, dims, rng);
    // Builds and times the kernel with `knobs` (and an autoscheduler);
    // nullopt if Halide rejects it.
    auto build = [&](const std::map<std::string, int> &knobs,
                     const std::string &autosched) -> std::optional<HalideKernel> {
      ScheduleDatabase db;
      db.path = "(etac tune)";
      db.kernels[gr.def.scheduleKey].knobs = knobs;
      KernelOptions o = base;
      o.schedules = &db;
      o.autoscheduler = autosched;
      try {
        std::optional<HalideKernel> k = makeKernel(*gr.op, o);
        if (k) k->pipeline.compile_jit(jit);
        return k;
      } catch (const std::exception &e) {
        // Halide rejecting a schedule (or a setting the kernel refuses):
        // that setting is out, the search goes on.
        if (autosched.empty())
          std::cerr << "etac tune: a setting of " << shortKey(gr.def.key) << " failed: " << e.what() << "\n";
        else
          tk.autoError = e.what();
        return std::nullopt;
      }
    };
    std::map<std::string, int> best;
    for (const Knob &k : gr.def.knobs) best[k.name] = k.defaultValue;
    std::optional<HalideKernel> defKernel = build(best, "");
    if (!defKernel) fail("the default schedule of kernel ", gr.def.key, " does not compile");
    double defMs = timeRuns(*defKernel, bufs, jit, perTrial), bestMs = defMs;
    std::optional<HalideKernel> bestKernel;
    std::set<std::map<std::string, int>> tried = {best};
    tk.trials = 1;
    // Coordinate descent: one knob at a time over its candidates, the others
    // at the best so far; again while a pass improves.
    for (bool improved = true; improved && since(kstart) < slice;) {
      improved = false;
      for (const Knob &knob : gr.def.knobs)
        for (int c : knob.candidates) {
          if (since(kstart) >= slice || since(start) >= opts.budgetSeconds) break;
          std::map<std::string, int> trial = best;
          trial[knob.name] = c;
          if (!tried.insert(trial).second) continue;
          std::optional<HalideKernel> k = build(trial, "");
          ++tk.trials;
          if (!k) continue;
          double t = timeRuns(*k, bufs, jit, perTrial);
          if (t < bestMs * kMargin) {
            best = trial, bestMs = t, bestKernel = std::move(k);
            improved = true;
          }
        }
    }
    // Time the winner and the default again, side by side: a win measured
    // while the machine was briefly quieter must hold up.
    if (bestKernel) {
      double again = timeRuns(*bestKernel, bufs, jit, perTrial),
             defAgain = timeRuns(*defKernel, bufs, jit, perTrial);
      defMs = std::min(defMs, defAgain);
      bestMs = std::max(bestMs, again);
      if (bestMs >= defMs * kMargin) {
        for (const Knob &k : gr.def.knobs) best[k.name] = k.defaultValue;
        bestMs = defMs;
        bestKernel.reset();
      }
    }
    tk.defaultMs = defMs;
    tk.tunedMs = bestMs;
    tk.knobs = bestKernel ? bestKernel->knobs : defKernel->knobs;
    tk.schedule = bestKernel ? bestKernel->schedule : defKernel->schedule;
    if (!opts.autoscheduler.empty() && since(start) < opts.budgetSeconds) {
      std::optional<HalideKernel> a = build(best, opts.autoscheduler);
      if (a && a->autoscheduler.empty())
        tk.autoError = "failed (see the warning above); default schedule used";
      if (a && !a->autoscheduler.empty()) {
        tk.autoMs = timeRuns(*a, bufs, jit, perTrial);
        if (tk.autoMs < tk.tunedMs * kMargin) {
          tk.autoscheduler = opts.autoscheduler;
          tk.tunedMs = tk.autoMs;
          tk.schedule = a->schedule;
        }
      }
    }
    if (opts.progress) {
      std::ostringstream line;
      line << std::fixed << std::setprecision(3) << "etac tune: [" << gi + 1 << "/" << groups.size() << "] "
           << shortKey(tk.key) << " x" << tk.calls << ": default " << tk.defaultMs << " ms, best "
           << tk.tunedMs << " ms (" << (tk.autoscheduler.empty() ? knobText(tk.knobs) : tk.autoscheduler)
           << ", " << tk.trials << " trials";
      if (tk.autoMs >= 0)
        line << "; " << opts.autoscheduler << " " << tk.autoMs << " ms";
      else if (!tk.autoError.empty())
        line << "; " << opts.autoscheduler << " failed";
      line << std::setprecision(0) << "); " << std::max(0.0, opts.budgetSeconds - since(start)) << " s left";
      std::cerr << line.str() << "\n";
    }
    r.kernels.push_back(std::move(tk));
  }
  r.seconds = since(start);
  return r;
}

}  // namespace etac::codegen
