// Schedule tuning (`etac tune`) and the schedule database it writes
// (schedules.json, read back by `etac compile --schedules`). The format is
// documented in docs/schedules.md.
//
// Tuning lowers an optimised graph to its distinct kernels (as compile
// does), and for each kernel, most FLOPs first, JIT-compiles candidate knob
// settings (Kernel.h: Knob) and times them on random buffers of the shapes
// the kernel sees at the given dynamic dims, keeping the default unless a
// candidate beats it. Timing needs the target to run here: it must be the
// host (or a subset of its features).
#pragma once

#include <string>
#include <vector>

#include "etac/codegen/Kernel.h"
#include "etac/ir/Graph.h"

namespace etac::codegen {

struct TuneOptions {
  std::string target = "host";
  // Values of the dynamic dims the kernels are timed at (absent: kEstimateDim).
  std::map<std::string, int64_t> dims;
  double budgetSeconds = 600;
  // Also time each kernel scheduled by this autoscheduler (adams2019,
  // mullapudi2016, li2018); where it is fastest, the database says to use it.
  std::string autoscheduler;
  bool progress = true;  // one line per kernel on stderr
};

struct TunedKernel {
  std::string key, op;
  int calls = 0;                        // ops of the graph using the kernel
  double flops = 0;                     // of all its calls, at the tuning dims
  std::vector<Knob> knobs;              // values: the best found
  double defaultMs = -1, tunedMs = -1;  // median of one call
  int trials = 0;                       // settings timed (the default included)
  std::string autoscheduler;            // set when the autoscheduled kernel won
  double autoMs = -1;                   // the autoscheduled kernel's time, if timed
  std::string autoError;                // why the autoscheduler failed, if it did
  std::string schedule;                 // the winning schedule's one-line description
};

struct TuneResult {
  std::string target;  // the Halide target string kernels were timed on
  std::map<std::string, int64_t> dims;
  std::vector<TunedKernel> kernels;  // the ones tuned, in tuning order
  size_t totalKernels = 0;           // distinct kernels of the graph
  size_t untried = 0;                // left at their defaults: budget spent
  size_t withoutKnobs = 0;           // nothing to tune (Conv, ...): defaults, not listed
  double seconds = 0;
};

// Tunes the kernels of `g` (an optimised graph; Block ops are inlined
// first). Throws etac::Error if the target cannot run here or a shape has
// no value at the dims.
TuneResult tuneModel(Graph &g, const TuneOptions &opts);

// Writes schedules.json (through a temporary file renamed into place).
void writeScheduleDatabase(const std::string &path, const TuneResult &r, const TuneOptions &opts,
                           const std::string &source);

// Reads a schedule database; throws etac::Error naming the file and what is
// wrong with it (not JSON, missing or mistyped fields, unknown
// autoscheduler, a kernel listed twice).
ScheduleDatabase readScheduleDatabase(const std::string &path);

// Throws etac::Error unless `t` runs on this machine (timing needs it).
void checkRunnableHere(const Halide::Target &t, const std::string &spelling);

// "host" or a Halide target string; throws etac::Error for anything else.
Halide::Target parseTargetSpec(const std::string &s);

}  // namespace etac::codegen
