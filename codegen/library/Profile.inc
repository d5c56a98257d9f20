// --profile: the time and FLOPs of every step of run(), and the report.
// Included by the generated NAME.cpp inside `namespace NAME { namespace {`,
// after the model's step table (kProfSteps, kProfNumSteps), and only when the
// library is compiled with --profile (<algorithm>, <chrono>, <vector>, <cstdio>).

struct ProfileData {
  double ms[kProfNumSteps + 1] = {};
  double flops[kProfNumSteps + 1] = {};  // summed over runs; < 0: the cost model does not know the step
  long long runs = 0;
  void add(int step, std::chrono::steady_clock::time_point t0, double f) {
    ms[step] += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    flops[step] = f < 0 || flops[step] < 0 ? -1.0 : flops[step] + f;
  }
};

// One table row: time per run, its share, GFLOP/s ("-" if unknown), then text.
void profRow(std::string &r, double ms, double total, double flops, const std::string &count,
             const std::string &text) {
  char buf[96];
  char gf[24] = "       -";
  if (flops >= 0 && ms > 0) std::snprintf(gf, sizeof gf, "%8.1f", flops / ms / 1e6);
  std::snprintf(buf, sizeof buf, "  %9.3f %5.1f%% %s %6s  ", ms, total > 0 ? 100 * ms / total : 0.0, gf,
                count.c_str());
  r += buf + text + "\n";
}

// The `top` kernels (every call of each summed) and the `top` steps, by time per run.
std::string profileReport(const ProfileData &d, int top) {
  if (d.runs == 0) return "profile: no run yet\n";
  double runs = double(d.runs), total = 0, totalFlops = 0, knownMs = 0;
  for (int i = 0; i < kProfNumSteps; ++i) {
    total += d.ms[i] / runs;
    if (d.flops[i] >= 0) totalFlops += d.flops[i] / runs, knownMs += d.ms[i] / runs;
  }
  char head[256];
  std::snprintf(
      head, sizeof head,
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
