// The generated code of `etac compile --profile`; see Profile.h.
#include "Profile.h"

#include <cmath>
#include <cstdio>
#include <sstream>

#include "Emit.h"
#include "etac/ir/Error.h"
#include "etac/passes/CostModel.h"

namespace etac::codegen {

namespace {

// The op's FLOPs with the dims bound, or nullopt if the cost model cannot say.
std::optional<double> flopsAt(const Op &op, const SymbolBindings &dims) {
  try {
    OpCost c;
    if (!opCost(op, dims, c)) return std::nullopt;
    return c.flops;
  } catch (const Error &) {
    return std::nullopt;
  }
}

}  // namespace

std::string stepFlopsExpr(const Step &s, const Program &p) {
  const Op &op = *s.op;
  if (p.symbols.empty()) {
    auto f = flopsAt(op, {});
    return f ? cppDouble(*f) : "-1.0";
  }
  if (p.symbols.size() > 1) return "-1.0";
  // Costs of the model's ops are polynomials of degree <= 2 in the sequence
  // length (attention is Lq x Lk): interpolate through three values of the
  // dim and accept the fit only if it predicts a fourth exactly.
  const std::string &sym = p.symbols[0];
  int64_t x0 = p.minDims.at(sym);
  double f[4];
  for (int i = 0; i < 4; ++i) {
    auto v = flopsAt(op, {{sym, x0 + i}});
    if (!v) return "-1.0";
    f[i] = *v;
  }
  double d1 = f[1] - f[0], d2 = f[2] - 2 * f[1] + f[0];
  double predicted = f[0] + 3 * d1 + 3 * d2;
  if (std::abs(predicted - f[3]) > 1e-9 * std::max(1.0, std::abs(f[3]))) return "-1.0";
  std::string t = "double(d_" + identifier(sym) + " - " + std::to_string(x0) + ")";
  return "(" + cppDouble(f[0]) + " + " + t + " * " + cppDouble(d1) + " + " + t + " * (" + t + " - 1) * " +
         cppDouble(d2 / 2) + ")";
}

std::string profileTables(const Program &p, const std::vector<std::string> &stepDescriptions) {
  std::ostringstream os;
  os << "// --profile: per step, what it runs; the times accumulate in Impl::prof.\n"
     << "struct ProfStep {\n  const char *op;\n  const char *kernel;  // kernel symbol, or the runtime "
        "fallback\n"
     << "  const char *schedule;\n};\n"
     << "const ProfStep kProfSteps[] = {\n";
  for (size_t i = 0; i < p.steps.size(); ++i) {
    const Step &s = p.steps[i];
    std::string kernel = s.kind == StepKind::Kernel ? p.kernels[s.kernel].fn : "runtime " + s.op->kind;
    std::string schedule = s.kind == StepKind::Kernel ? p.kernels[s.kernel].kernel.schedule : "plain C++";
    os << "    {" << cppString(stepDescriptions.at(i)) << ", " << cppString(kernel) << ", "
       << cppString(schedule) << "},\n";
  }
  if (p.steps.empty()) os << "    {\"\", \"\", \"\"},\n";
  os << "};\nconstexpr int kProfNumSteps = " << p.steps.size() << ";\n\n";
  os << R"GEN(struct ProfileData {
  double ms[kProfNumSteps + 1] = {};
  double flops[kProfNumSteps + 1] = {};  // summed over runs; < 0: the cost model does not know the step
  long long runs = 0;
  void add(int step, std::chrono::steady_clock::time_point t0, double f) {
    ms[step] += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    flops[step] = f < 0 || flops[step] < 0 ? -1.0 : flops[step] + f;
  }
};

// One table row: time per run, its share, GFLOP/s ("-" if unknown), then text.
void profRow(std::string &r, double ms, double total, double flops, const std::string &count, const std::string &text) {
  char buf[96];
  char gf[24] = "       -";
  if (flops >= 0 && ms > 0) std::snprintf(gf, sizeof gf, "%8.1f", flops / ms / 1e6);
  std::snprintf(buf, sizeof buf, "  %9.3f %5.1f%% %s %6s  ", ms, total > 0 ? 100 * ms / total : 0.0, gf, count.c_str());
  r += buf + text + "\n";
}
)GEN";
  return os.str();
}

std::string profileMethods() {
  return R"GEN(std::string Model::profile_report(int top) const {
  const ProfileData &d = impl_->prof;
  if (d.runs == 0) return "profile: no run yet\n";
  double runs = double(d.runs), total = 0, totalFlops = 0, knownMs = 0;
  for (int i = 0; i < kProfNumSteps; ++i) {
    total += d.ms[i] / runs;
    if (d.flops[i] >= 0) totalFlops += d.flops[i] / runs, knownMs += d.ms[i] / runs;
  }
  char head[256];
  std::snprintf(head, sizeof head,
                "profile: %lld runs, %.3f ms per run in the %d steps; %.6g GFLOP per run counted (%.1f GFLOP/s over "
                "the steps the cost model knows, %.1f GFLOP/s over the whole run)\n",
                d.runs, total, kProfNumSteps, totalFlops / 1e9, knownMs > 0 ? totalFlops / knownMs / 1e6 : 0.0,
                total > 0 ? totalFlops / total / 1e6 : 0.0);
  std::string r = head;
  // Per kernel (or fallback kind): every call summed.
  struct Group {
    std::string name, schedule;
    double ms = 0, flops = 0;
    int calls = 0;
  };
  std::vector<Group> groups;
  for (int i = 0; i < kProfNumSteps; ++i) {
    Group *g = nullptr;
    for (Group &x : groups)
      if (x.name == kProfSteps[i].kernel) g = &x;
    if (!g) {
      groups.push_back({kProfSteps[i].kernel, kProfSteps[i].schedule});
      g = &groups.back();
    }
    g->ms += d.ms[i] / runs;
    g->flops = d.flops[i] < 0 || g->flops < 0 ? -1.0 : g->flops + d.flops[i] / runs;
    ++g->calls;
  }
  std::sort(groups.begin(), groups.end(), [](const Group &a, const Group &b) { return a.ms > b.ms; });
  r += "top kernels (all calls of each, per run):\n         ms      %  GFLOP/s  calls  kernel: schedule\n";
  for (int i = 0; i < int(groups.size()) && i < top; ++i)
    profRow(r, groups[i].ms, total, groups[i].flops, std::to_string(groups[i].calls),
            groups[i].name + ": " + groups[i].schedule);
  std::vector<int> order(kProfNumSteps);
  for (int i = 0; i < kProfNumSteps; ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](int a, int b) { return d.ms[a] > d.ms[b]; });
  r += "top steps (per run):\n         ms      %  GFLOP/s   step  op [kernel]\n";
  for (int i = 0; i < kProfNumSteps && i < top; ++i) {
    int s = order[i];
    profRow(r, d.ms[s] / runs, total, d.flops[s] < 0 ? -1.0 : d.flops[s] / runs, std::to_string(s),
            std::string(kProfSteps[s].op) + " [" + kProfSteps[s].kernel + "]");
  }
  return r;
}

void Model::reset_profile() { impl_->prof = ProfileData(); }
)GEN";
}

}  // namespace etac::codegen
