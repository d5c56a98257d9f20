// compileModel: inline blocks, lower, compile each distinct kernel once,
// emit the library into a temporary folder and move it into place, so a
// failed compile never leaves a half-written OUT.
#include <stdlib.h>
#if defined(__x86_64__) || defined(__i386__)
#include <cpuid.h>
#endif

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "Emit.h"
#include "KernelObject.h"
#include "ScratchBound.h"
#include "Variants.h"
#include "etac/codegen/Codegen.h"
#include "etac/codegen/Tune.h"
#include "etac/ir/Error.h"
#include "etac/ir/Outline.h"
#include "etac/passes/FrameSeparable.h"
#include "etac/passes/Pass.h"
#include "etac/runtime/Weights.h"

namespace fs = std::filesystem;

namespace etac::codegen {

namespace {

bool writtenByEtac(const fs::path &dir) {
  std::ifstream f(dir / "manifest.json");
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str().find("\"generator\": \"etac\"") != std::string::npos;
}

// Refuses an OUT that would lose someone's files.
void checkOutDir(const fs::path &out, bool force) {
  if (!fs::exists(out)) return;
  check(fs::is_directory(out), out.string(), " exists and is not a directory");
  if (fs::is_empty(out) || writtenByEtac(out) || force) return;
  fail(out.string(), " exists, is not empty and was not written by etac; pass --force to replace it");
}

// Which operand each input argument of a kernel is: the kernel library names
// them in<i> (operand i), so a kernel may leave out an operand it bakes in;
// otherwise they are the present operands in order (Kernel.h).
std::vector<size_t> argumentOperands(const HalideKernel &k, const Op &op) {
  std::vector<size_t> present, named;
  for (size_t i = 0; i < op.inputs.size(); ++i)
    if (op.inputs[i]) present.push_back(i);
  for (const Halide::Argument &a : k.arguments) {
    if (a.kind == Halide::Argument::OutputBuffer) continue;
    char *end = nullptr;
    size_t i = a.name.rfind("in", 0) == 0 ? std::strtoul(a.name.c_str() + 2, &end, 10) : 0;
    if (!end || *end || i >= op.inputs.size() || !op.inputs[i]) return present;
    named.push_back(i);
  }
  return named;
}

// The Halide types of a kernel's call arguments: its input arguments, then
// its pipeline's outputs.
std::vector<Halide::Type> argumentTypes(const HalideKernel &k, const Op &op,
                                        const std::vector<size_t> &operands) {
  std::vector<Halide::Type> types;
  for (const Halide::Argument &a : k.arguments)
    if (a.kind != Halide::Argument::OutputBuffer) types.push_back(a.type);
  check(types.size() == operands.size(), "kernel ", k.key, " for ", op.describe(), " takes ", types.size(),
        " inputs, but the op has ", operands.size(), " operands");
  std::vector<Halide::Func> outs = k.pipeline.outputs();
  check(outs.size() == op.outputs.size(), "kernel ", k.key, " for ", op.describe(), " has ", outs.size(),
        " outputs, but the op has ", op.outputs.size(), " results");
  for (Halide::Func &f : outs) types.push_back(f.output_types()[0]);
  return types;
}

std::vector<Halide::Argument> inputArguments(const HalideKernel &k) {
  std::vector<Halide::Argument> r;
  for (const Halide::Argument &a : k.arguments)
    if (a.kind != Halide::Argument::OutputBuffer) r.push_back(a);
  return r;
}

// Progress lines count [done + i / total] over all the programs of one
// compile (one, or three with --stream), the Halide runtime last.
void compileKernels(Program &p, const Halide::Target &target, const fs::path &dir, bool progress, size_t done,
                    size_t total, const KernelOptions &kopts, size_t &autoFailures) {
  fs::create_directories(dir / "kernels");
  // Halide buffers index with int32: every kernel operand must fit.
  for (const Step &s : p.steps) {
    if (s.kind != StepKind::Kernel) continue;
    for (int b : s.outputs) {
      const Buffer &buf = p.buffers[b];
      check(buf.maxBytes / dtypeSize(buf.value->type.dtype) < (uint64_t(1) << 31), "value %", buf.value->name,
            " has more than 2^31 elements at the maximum dims; lower --max-dim");
    }
    for (int b : s.inputs) {
      const Buffer &buf = p.buffers[b];
      check(buf.maxBytes / dtypeSize(buf.value->type.dtype) < (uint64_t(1) << 31), "value %", buf.value->name,
            " has more than 2^31 elements at the maximum dims; lower --max-dim");
    }
  }
  std::vector<bool> typed(p.kernels.size(), false);
  for (Step &s : p.steps) {
    if (s.kind != StepKind::Kernel) continue;
    CompiledKernel &k = p.kernels[s.kernel];
    if (!typed[s.kernel]) {
      k.operands = argumentOperands(k.kernel, *s.op);
      k.argTypes = argumentTypes(k.kernel, *s.op, k.operands);
      typed[s.kernel] = true;
    }
    // The buffers passed: fewer than planned if the kernel bakes an operand
    // in (the plan, which kept them alive, stays valid).
    s.inputs.clear();
    for (size_t i : k.operands) s.inputs.push_back(s.operandBuffer.at(i));
  }
  Halide::Target kt = target.with_feature(Halide::Target::NoRuntime);
  for (size_t i = 0; i < p.kernels.size(); ++i) {
    CompiledKernel &k = p.kernels[i];
    if (progress)
      std::cerr << "etac compile: [" << done + i + 1 << "/" << total << "] kernel " << k.fn << " (" << k.uses
                << " call" << (k.uses == 1 ? "" : "s") << ")\n";
    auto compile = [&] {
      Halide::Internal::Stmt body;
      captureLoweredBody(k.kernel.pipeline, &body);
      Halide::Module m = k.kernel.pipeline.compile_to_module(inputArguments(k.kernel), k.fn, kt);
      k.kernel.pipeline.clear_custom_lowering_passes();
      writeKernelObject(m, kt, (dir / "kernels" / (k.fn + ".o")).string());
      std::vector<std::string> names;
      for (const Halide::Internal::LoweredFunc &f : m.functions())
        if (f.name == k.fn)
          for (const Halide::Internal::LoweredArgument &a : f.args) names.push_back(a.name);
      // Its scratch at every call's maximum shapes, for slabs sized up front.
      for (const Step &s : p.steps) {
        if (s.kind != StepKind::Kernel || s.kernel != static_cast<int>(i)) continue;
        std::vector<std::vector<std::pair<int64_t, int64_t>>> extents;
        for (const std::vector<int> *bufs : {&s.inputs, &s.outputs})
          for (int b : *bufs) {
            std::vector<std::pair<int64_t, int64_t>> shape = shapeRange(p, b);
            extents.emplace_back(shape.rbegin(), shape.rend());  // Halide: innermost first
          }
        std::optional<uint64_t> bytes = peakScratchBytes(body, names, extents);
        if (!bytes) {
          p.unboundedScratch.push_back(k.fn);
          break;
        }
        p.threadScratchBytes = std::max(p.threadScratchBytes, *bytes);
      }
    };
    const Op *op = nullptr;  // the first op the kernel is for, for messages
    for (const Step &s : p.steps)
      if (!op && s.kind == StepKind::Kernel && s.kernel == static_cast<int>(i)) op = s.op;
    try {
      compile();
    } catch (const Halide::Error &e) {
      if (k.kernel.autoscheduler.empty())
        fail("Halide failed to compile the kernel of ", op->describe(), " (", k.kernel.key, "): ", e.what());
      // An autoscheduled pipeline Halide rejects: the default schedule.
      std::string msg = e.what();
      if (size_t nl = msg.find('\n'); nl != std::string::npos) msg = msg.substr(0, nl);
      std::cerr << "etac: warning: the " << k.kernel.autoscheduler << " schedule of kernel " << k.kernel.key
                << " does not compile (" << msg << "); using its default schedule\n";
      ++autoFailures;
      k.kernel = *makeManualKernel(*op, kopts);
      try {
        compile();
      } catch (const Halide::Error &e2) {
        fail("Halide failed to compile the kernel of ", op->describe(), " (", k.kernel.key, "): ", e2.what());
      }
    }
  }
}

// Moves the finished `tmp` to `out`, replacing what was there.
void moveIntoPlace(const fs::path &tmp, const fs::path &out) {
  if (!fs::exists(out)) {
    fs::rename(tmp, out);
    return;
  }
  fs::path old = tmp.string() + ".old";
  fs::rename(out, old);
  fs::rename(tmp, out);
  fs::remove_all(old);
}

}  // namespace

namespace {

// The host's features as CPUID states them. avx512_sapphirerapids, which
// Halide 14 reports for any CPU with AVX512-BF16, stays only where CPUID says
// AVX512-BF16 (leaf 7 subleaf 1, EAX bit 5) is there: etac uses it for
// vdpbf16ps and compiles it for a CPU without AVX512-FP16 and AMX
// (KernelObject.h), so it runs on Sapphire Rapids and Zen 4/5 alike.
Halide::Target hostTarget() {
  Halide::Target t = Halide::get_host_target();
#if defined(__x86_64__) || defined(__i386__)
  unsigned a = 0, b = 0, c = 0, d = 0;
  bool bf16 = __get_cpuid_count(7, 1, &a, &b, &c, &d) && (a & (1u << 5));
  if (!bf16 && t.has_feature(Halide::Target::AVX512_SapphireRapids))
    t = t.without_feature(Halide::Target::AVX512_SapphireRapids);
#endif
  return t;
}

// Halide links its vdpbf16ps wrappers into a kernel only when the target has
// the avx512 feature too.
Halide::Target completed(Halide::Target t) {
  if (t.arch == Halide::Target::X86 && t.has_feature(Halide::Target::AVX512_SapphireRapids))
    t = t.with_feature(Halide::Target::AVX512);
  return t;
}

}  // namespace

Halide::Target parseTargetSpec(const std::string &s) {
  if (s == "host") return completed(hostTarget());
  check(
      Halide::Target::validate_target_string(s), "--target '", s,
      "' is not a target (host, x86-64-linux-avx2, x86-64-linux-avx512_skylake, arm-64-linux, or any Halide "
      "target string)");
  return completed(Halide::Target(s));
}

Precision parsePrecision(const std::string &s) {
  if (s == "fp32") return Precision::FP32;
  if (s == "bf16") return Precision::BF16;
  fail("--precision '", s, "' is not a precision (fp32, bf16)");
}

// The lowering-preparation passes (PrepareLowering.cpp); etac compile runs
// them in its pass pipeline already, where they change nothing here.
void prepareForLowering(Graph &g) {
  for (const std::string &name : loweringPipeline()) PassRegistry::get().create(name)->run(g);
}

namespace {

// The options every kernel is made with: target, tuned schedules, autoscheduler.
// With several variants (`anyVariant`), the schedule database applies to the
// variant of its target only.
KernelOptions kernelOptions(const CompileOptions &opts, const Halide::Target &target,
                            std::optional<ScheduleDatabase> &db, bool anyVariant = false) {
  KernelOptions k;
  k.target = target;
  k.precision = opts.precision;
  if (!opts.schedules.empty()) {
    if (!db) db = readScheduleDatabase(opts.schedules);
    // Knob values are only known to be good on the target they were timed on.
    Halide::Target tuned(db->target);
    check(anyVariant || tuned == target, opts.schedules, ": tuned for target ", db->target,
          ", but compiling for ", target.to_string(), "; tune for this target or leave out --schedules");
    if (tuned == target) k.schedules = &*db;
  }
  k.autoscheduler = opts.autoscheduler;
  k.estimateDims = opts.estimateDims;
  return k;
}

CompileSummary summarize(const Program &p) {
  CompileSummary s;
  for (const CompiledKernel &k : p.kernels) {
    s.tunedKernels += k.kernel.tuned;
    s.autoscheduledKernels += !k.kernel.autoscheduler.empty();
  }
  s.kernels = p.kernels.size();
  for (const Step &st : p.steps) (st.kind == StepKind::Kernel ? s.kernelCalls : s.fallbackCalls)++;
  s.views = p.views;
  s.arenaBytes = p.plan.arenaBytes;
  s.sumBytes = p.plan.sumBytes;
  s.weightBytes = p.weightBytes;
  s.scratchBytesPerThread = p.threadScratchBytes;
  s.unboundedScratchKernels = p.unboundedScratch.size();
  return s;
}

}  // namespace

CompileSummary planModel(Graph &g, const CompileOptions &opts, std::map<std::string, int> *missing) {
  prepareForLowering(g);
  std::optional<ScheduleDatabase> db;
  // Several variants plan alike: the first's plan.
  KernelOptions kopts = kernelOptions(opts, parseVariants(opts.target).at(0).target, db, true);
  KernelProvider real = opts.kernels ? opts.kernels : KernelProvider(makeKernel);
  auto provider = [&](const Op &op, const KernelOptions &ko) -> std::optional<HalideKernel> {
    try {
      if (auto k = real(op, ko)) return k;
    } catch (const KernelUnsupported &) {
    }
    if (hasFallback(op)) return std::nullopt;
    if (missing) ++(*missing)[op.kind];
    HalideKernel k;  // a stand-in, never compiled
    k.key = "missing:" + op.kind;
    k.opKind = op.kind;
    return k;
  };
  return summarize(lower(g, kopts, opts.maxDims, provider));
}

namespace {

// The bytes a weight buffer takes in weights.bin (packed or as it is).
Tensor weightTensor(const Buffer &b) {
  const Tensor *t = constantOf(b.value);
  return b.pack ? b.pack(*t) : *t;
}

// Lays out the weights of `parts` after `full`'s in one weights.bin: a
// weight that `full` holds too (the same constant, in the same bytes once
// packed) is read from full's copy; the others follow, in order. Returns the
// payload's bytes after the header.
uint64_t shareWeights(const Program &full, const std::vector<Program *> &parts) {
  std::map<const void *, std::vector<const Buffer *>> byData;  // full's weights, by their constant's data
  for (const Buffer &b : full.buffers)
    if (b.storage == Storage::Weight) byData[constantOf(b.value)->raw()].push_back(&b);
  uint64_t cursor = full.weightBytes;
  for (Program *part : parts)
    for (Buffer &b : part->buffers) {
      if (b.storage != Storage::Weight) continue;
      const Buffer *same = nullptr;
      auto it = byData.find(constantOf(b.value)->raw());
      if (it != byData.end()) {
        Tensor mine = weightTensor(b);
        for (const Buffer *c : it->second) {
          if (bool(c->pack) != bool(b.pack) || c->packedShape != b.packedShape) continue;
          Tensor theirs = weightTensor(*c);
          if (theirs.nbytes() == mine.nbytes() &&
              (mine.nbytes() == 0 || std::memcmp(theirs.raw(), mine.raw(), mine.nbytes()) == 0)) {
            same = c;
            break;
          }
        }
      }
      if (same) {
        b.offset = same->offset;
        continue;
      }
      b.offset = rt::kWeightsHeaderBytes + alignUp(cursor);
      cursor = alignUp(cursor) + b.maxBytes;
    }
  return cursor;
}

}  // namespace

CompileSummary compileModel(Graph &g, const std::string &outDir, const CompileOptions &opts) {
  check(!opts.name.empty() && identifier(opts.name) == opts.name && opts.name[0] != '_', "--name '",
        opts.name, "' must be a C identifier (letters, digits, _; not starting with a digit or _)");
  // --target T1,T2,...: the graph lowered once per target, each program's
  // kernels suffixed with its variant's name, the library choosing one at
  // construction (Variants.h, codegen/library/CpuFeatures.inc).
  std::vector<Variant> variants = parseVariants(opts.target);
  const bool multi = variants.size() > 1;
  check(!(multi && opts.stream), "--stream with several --target variants is not supported yet");
  check(!(multi && opts.profile), "--profile with several --target variants is not supported yet");
  Halide::Target target = variants[0].target;
  fs::path out = fs::absolute(outDir).lexically_normal();
  if (out.filename().empty()) out = out.parent_path();
  checkOutDir(out, opts.force);
  std::optional<ScheduleDatabase> db;
  std::vector<KernelOptions> vopts;
  for (const Variant &v : variants) vopts.push_back(kernelOptions(opts, v.target, db, multi));
  if (multi && db) {
    bool matched = false;
    for (const KernelOptions &k : vopts) matched |= k.schedules != nullptr;
    check(matched, opts.schedules, ": tuned for target ", db->target, ", which is none of --target ",
          opts.target, "; tune for one of them or leave out --schedules");
  }
  KernelOptions kopts = vopts[0];

  prepareForLowering(g);
  KernelProvider provider = opts.kernels ? opts.kernels : KernelProvider(makeKernel);
  std::vector<Program> programs;
  programs.reserve(variants.size());
  for (size_t v = 0; v < variants.size(); ++v) {
    programs.push_back(lower(g, vopts[v], opts.maxDims, provider));
    if (multi)
      for (CompiledKernel &k : programs.back().kernels) k.fn += "_" + identifier(variants[v].name);
  }
  Program &p = programs[0];
  uint64_t variantWeightBytes = 0;  // all variants' weights.bin payload (identical weights shared)
  if (multi) {
    std::vector<Program *> others;
    for (size_t v = 1; v < programs.size(); ++v) others.push_back(&programs[v]);
    variantWeightBytes = shareWeights(p, others);
  }
  // --stream: the model's streaming form (etac/passes/FrameSeparable.h)
  // lowered beside it, its two parts' kernels named apart so that all three
  // programs link into one library, their weights after the full model's.
  std::optional<StreamParts> stream;
  if (opts.stream) {
    stream.emplace();
    try {
      stream->split = splitFramePrefix(g);
    } catch (const Error &e) {
      fail(opts.source.empty() ? std::string() : opts.source + ": ", "--stream: ", e.what());
    }
    // As --stream-part compiles each part (a no-op on a prepared graph's parts).
    prepareForLowering(*stream->split.frame);
    prepareForLowering(*stream->split.rest);
    // lower(g) above checked --max-dim against the model's dims; each part
    // takes those of its own (the frame part has none of the text's).
    auto maxDimsOf = [&](const Graph &part) {
      std::map<std::string, int64_t> r;
      for (const Value *v : part.inputs)
        for (const Dim &d : v->type.dims)
          if (auto s = d.asSymbol(); s && opts.maxDims.count(*s)) r[*s] = opts.maxDims.at(*s);
      return r;
    };
    stream->frame = lower(*stream->split.frame, kopts, maxDimsOf(*stream->split.frame), provider);
    stream->rest = lower(*stream->split.rest, kopts, maxDimsOf(*stream->split.rest), provider);
    for (auto [part, prefix] :
         {std::pair{&stream->frame, "etac_frame_"}, std::pair{&stream->rest, "etac_rest_"}})
      for (CompiledKernel &k : part->kernels) k.fn = prefix + k.fn.substr(std::string("etac_").size());
    stream->weightBytes = shareWeights(p, {&stream->frame, &stream->rest});
  }

  fs::create_directories(out.parent_path());
  std::string pattern = out.string() + ".tmp-XXXXXX";
  check(mkdtemp(pattern.data()) != nullptr, out.string(), ": cannot create a temporary folder beside it");
  fs::path tmp = pattern;
  size_t autoFailures = 0;
  try {
    size_t kernels =
        p.kernels.size() + (stream ? stream->frame.kernels.size() + stream->rest.kernels.size() : 0);
    for (size_t v = 1; v < programs.size(); ++v) kernels += programs[v].kernels.size();
    compileKernels(p, target, tmp, opts.progress, 0, kernels + 1, kopts, autoFailures);
    for (size_t v = 1, done = p.kernels.size(); v < programs.size(); done += programs[v++].kernels.size())
      compileKernels(programs[v], variants[v].target, tmp, opts.progress, done, kernels + 1, vopts[v],
                     autoFailures);
    if (stream) {
      compileKernels(stream->frame, target, tmp, opts.progress, p.kernels.size(), kernels + 1, kopts,
                     autoFailures);
      compileKernels(stream->rest, target, tmp, opts.progress,
                     p.kernels.size() + stream->frame.kernels.size(), kernels + 1, kopts, autoFailures);
    }
    if (opts.progress)
      std::cerr << "etac compile: [" << kernels + 1 << "/" << kernels + 1 << "] Halide runtime\n";
    // One runtime for all variants: compiled for what every variant's target has.
    Halide::compile_standalone_runtime((tmp / "kernels" / "halide_runtime.o").string(),
                                       runtimeTarget(variants));
    std::string targets;
    for (const Variant &v : variants) targets += (targets.empty() ? "" : ",") + v.target.to_string();
    EmitInput in{g, p, opts, targets, {}, 0, stream ? &*stream : nullptr, {}};
    for (size_t v = 0; v < variants.size(); ++v)
      in.variants.push_back(
          {variants[v].name, variants[v].needs, variants[v].target.to_string(), &programs[v]});
    if (stream) {
      buildWeights({&p, &stream->frame, &stream->rest}, stream->weightBytes, in.weights, in.fingerprint);
    } else if (multi) {
      std::vector<const Program *> all;
      for (const Program &q : programs) all.push_back(&q);
      buildWeights(all, variantWeightBytes, in.weights, in.fingerprint);
    } else {
      buildWeights(p, in.weights, in.fingerprint);
    }
    emitSources(tmp.string(), in);
    emitWeights(tmp.string(), in);
    emitCMake(tmp.string(), in);
    emitRuntimeFiles(tmp.string());
    emitManifest(tmp.string(), in);
    moveIntoPlace(tmp, out);
  } catch (...) {
    std::error_code ec;
    fs::remove_all(tmp, ec);
    throw;
  }

  CompileSummary sum = summarize(p);
  for (size_t v = 1; v < programs.size(); ++v) {  // the other variants' kernels, scratch and weights
    sum.kernels += programs[v].kernels.size();
    sum.scratchBytesPerThread = std::max(sum.scratchBytesPerThread, programs[v].threadScratchBytes);
    sum.arenaBytes = std::max(sum.arenaBytes, programs[v].plan.arenaBytes);
  }
  if (multi) sum.weightBytes = variantWeightBytes;
  for (const Variant &v : variants) sum.variants.push_back(v.name);
  if (stream) {  // the parts' kernels and weights too (their arenas share the full model's)
    sum.kernels += stream->frame.kernels.size() + stream->rest.kernels.size();
    sum.weightBytes = stream->weightBytes;
    sum.arenaBytes = std::max({sum.arenaBytes, stream->frame.plan.arenaBytes, stream->rest.plan.arenaBytes});
  }
  sum.autoscheduleFailures = autoFailures;
  return sum;
}

}  // namespace etac::codegen
