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
  return os.str();
}

}  // namespace etac::codegen
