// The generated C++: a model class whose run() is one call per lowered step,
// each with a comment naming the IR op it came from, over buffers whose
// shapes are computed from the dynamic dims read off the input shapes.
#include "Emit.h"

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <tuple>

#include "EmbeddedFiles.h"
#include "Fallback.h"
#include "Profile.h"
#include "etac/ir/Error.h"
#include "etac/runtime/Weights.h"

namespace fs = std::filesystem;

namespace etac::codegen {

void writeFile(const std::string &path, const std::string &text) {
  fs::create_directories(fs::path(path).parent_path());
  std::ofstream f(path, std::ios::binary);
  f << text;
  check(bool(f), path, ": write failed");
}

namespace {

const char *dtypeEnum(DType t) {
  switch (t) {
    case DType::F32:
      return "f32";
    case DType::F64:
      return "f64";
    case DType::F16:
      return "f16";
    case DType::BF16:
      return "bf16";
    case DType::I8:
      return "i8";
    case DType::I16:
      return "i16";
    case DType::I32:
      return "i32";
    case DType::I64:
      return "i64";
    case DType::U8:
      return "u8";
    case DType::U16:
      return "u16";
    case DType::U32:
      return "u32";
    case DType::U64:
      return "u64";
    case DType::Bool:
      return "boolean";
  }
  return "f32";
}

// A dim as a C++ expression over the d_<symbol> variables of run().
std::string dimExpr(const Dim &d) {
  if (d.isConstant()) return std::to_string(d.value()) + "LL";
  std::string r;
  for (const auto &[s, c] : d.terms()) {
    std::string term = (c == 1 ? "" : std::to_string(c) + " * ") + "d_" + identifier(s);
    r += r.empty() ? term : " + " + term;
  }
  if (d.constantPart() > 0) r += " + " + std::to_string(d.constantPart());
  if (d.constantPart() < 0) r += " - " + std::to_string(-d.constantPart());
  return "(" + r + ")";
}

std::string shapeText(const TensorType &t) {
  std::string r = "[";
  for (size_t i = 0; i < t.dims.size(); ++i) r += (i ? "," : "") + t.dims[i].str();
  return r + "]";
}

// "%h = Linear(%x, %w) : f32[1,L,128]" for the comment above a call.
std::string describeOp(const Op &op) {
  std::string r;
  for (size_t i = 0; i < op.outputs.size(); ++i) r += (i ? ", %" : "%") + op.outputs[i]->name;
  r += " = " + op.kind + "(";
  for (size_t i = 0; i < op.inputs.size(); ++i)
    r += std::string(i ? ", " : "") + (op.inputs[i] ? "%" + op.inputs[i]->name : "_");
  r += ") : " + op.output(0)->type.str();
  return r;
}

std::string halideTypeExpr(const Halide::Type &t) {
  // bfloat before float: Halide's is_float() is true for both.
  const char *code = t.is_bfloat()  ? "halide_type_bfloat"
                     : t.is_float() ? "halide_type_float"
                     : t.is_uint()  ? "halide_type_uint"
                                    : "halide_type_int";
  return "halide_type_t(" + std::string(code) + ", " + std::to_string(t.bits()) + ")";
}

}  // namespace

std::string intList(const std::vector<int64_t> &v) {
  std::string r;
  for (size_t i = 0; i < v.size(); ++i) r += (i ? ", " : "") + std::to_string(v[i]) + "LL";
  return r;
}

namespace {

// Prints run()'s body: pointers and shapes of every buffer, then the steps.
class RunWriter {
 public:
  RunWriter(const EmitInput &in, std::ostringstream &os) : in_(in), p_(in.program), os_(os) {}

  void write() {
    const Graph &g = in_.graph;
    os_ << "  // Dynamic dims, read off the input shapes.\n";
    for (const std::string &s : p_.symbols) os_ << "  int64_t d_" << identifier(s) << " = -1;\n";
    for (size_t i = 0; i < g.inputs.size(); ++i) checkInput(i);
    for (const std::string &s : p_.symbols)
      os_ << "  if (d_" << identifier(s) << " < " << p_.minDims.at(s) << " || d_" << identifier(s) << " > "
          << p_.maxDims.at(s) << ") return Status::error(\"dynamic dim " << s << " = \" + std::to_string(d_"
          << identifier(s) << ") + \" is outside [" << p_.minDims.at(s) << ", " << p_.maxDims.at(s)
          << "] (the model's minimum, the maximum it was compiled for)\");\n";
    for (size_t i = 0; i < g.inputs.size(); ++i) checkInputDims(i);
    checkBytes();
    os_ << "\n  // set_num_threads() resizes the kernels' pool only while no run is in flight.\n"
        << "  std::shared_lock<std::shared_mutex> pool(poolLock());\n";
    os_ << "\n  char *const A = impl_->arena;\n  const char *const W = impl_->weights;\n";
    os_ << "  // Every buffer: its bytes and its shape.\n";
    for (size_t b = 0; b < p_.buffers.size(); ++b) declareBuffer(int(b));
    bool profile = in_.opts.profile;
    for (size_t i = 0; i < p_.steps.size(); ++i) {
      const Step &s = p_.steps[i];
      os_ << "\n  // " << describeOp(*s.op) << "\n  {\n";
      if (profile) os_ << "    const auto t0 = std::chrono::steady_clock::now();\n";
      if (s.kind == StepKind::Kernel)
        kernelCall(s);
      else
        fallbackCall(s);
      if (profile) os_ << "    impl_->prof.add(" << i << ", t0, " << stepFlopsExpr(s, p_) << ");\n";
      os_ << "  }\n";
    }
    os_ << "\n";
    if (profile) os_ << "  ++impl_->prof.runs;\n";
    for (size_t j = 0; j < g.outputs.size(); ++j) {
      int b = p_.bufferOf.at(g.outputs[j]);
      os_ << "  out.t[" << j << "] = tensor(" << ptr(b) << ", DType::" << dtypeEnum(g.outputs[j]->type.dtype)
          << ", " << g.outputs[j]->type.rank() << ", s" << b << ", out_bytes[" << j << "]);  // "
          << g.outputs[j]->name << "\n"
          << "  if (out.into[" << j << "].data) {\n"
          << "    std::memcpy(out.into[" << j << "].data, " << ptr(b) << ", out_bytes[" << j << "]);\n"
          << "    out.t[" << j << "].data = out.into[" << j << "].data;\n  }\n";
    }
    os_ << "  return Status();\n";
  }

 private:
  std::string ptr(int b) const { return "p" + std::to_string(b); }
  int rank(int b) const { return p_.buffers[b].rank(); }
  size_t elem(int b) const { return dtypeSize(p_.buffers[b].value->type.dtype); }
  std::string rb(int b) const {
    return "rb(" + ptr(b) + ", " + std::to_string(rank(b)) + ", s" + std::to_string(b) + ", " +
           std::to_string(elem(b)) + ")";
  }

  void checkInput(size_t i) {
    const Value *v = in_.graph.inputs[i];
    std::string name = cppString(v->name);
    os_ << "  {  // input " << v->name << ": " << v->type.str() << "\n"
        << "    const Tensor &t = in.t[" << i << "];\n"
        << "    if (!t.data && !empty_shape(t)) return Status::error(std::string(\"input '\") + " << name
        << " + \"' has no data\");\n"
        << "    if (t.dtype != DType::" << dtypeEnum(v->type.dtype)
        << ") return Status::error(std::string(\"input '\") + " << name
        << " + \"' has dtype \" + dtype_name(t.dtype) + \", expected " << dtypeName(v->type.dtype) << "\");\n"
        << "    if (t.rank != " << v->type.rank() << ") return Status::error(std::string(\"input '\") + "
        << name << " + \"' has rank \" + std::to_string(t.rank) + \", expected " << v->type.rank() << " ("
        << v->type.str() << ")\");\n";
    for (size_t a = 0; a < v->type.rank(); ++a)
      if (auto s = v->type.dims[a].asSymbol())
        os_ << "    if (d_" << identifier(*s) << " < 0) d_" << identifier(*s) << " = t.shape[" << a << "];\n";
    os_ << "  }\n";
  }

  // Bytes of a value of type t, as a C++ expression over the dynamic dims.
  static std::string bytesExpr(const TensorType &t) {
    std::string r = "size_t(" + std::to_string(dtypeSize(t.dtype)) + ")";
    for (const Dim &d : t.dims) r += " * size_t(" + dimExpr(d) + ")";
    return r;
  }

  // Once every dim is known: the caller's byte counts of the inputs (when
  // given) and of the output buffers, before anything is computed.
  void checkBytes() {
    const Graph &g = in_.graph;
    for (size_t i = 0; i < g.inputs.size(); ++i)
      os_ << "  if (in.t[" << i << "].bytes && in.t[" << i << "].bytes < " << bytesExpr(g.inputs[i]->type)
          << ") return bytes_error(\"input\", " << cppString(g.inputs[i]->name) << ", in.t[" << i
          << "].bytes, " << bytesExpr(g.inputs[i]->type) << ");\n";
    os_ << "  const size_t out_bytes[] = {";
    for (size_t j = 0; j < g.outputs.size(); ++j) os_ << (j ? ", " : "") << bytesExpr(g.outputs[j]->type);
    os_ << "};\n";
    for (size_t j = 0; j < g.outputs.size(); ++j)
      os_ << "  if (out.into[" << j << "].data && out.into[" << j << "].bytes < out_bytes[" << j
          << "]) return bytes_error(\"output buffer\", " << cppString(g.outputs[j]->name) << ", out.into["
          << j << "].bytes, out_bytes[" << j << "]);\n";
  }

  void checkInputDims(size_t i) {
    const Value *v = in_.graph.inputs[i];
    for (size_t a = 0; a < v->type.rank(); ++a)
      os_ << "  if (in.t[" << i << "].shape[" << a << "] != " << dimExpr(v->type.dims[a])
          << ") return dim_error(" << cppString(v->name) << ", " << a << ", in.t[" << i << "].shape[" << a
          << "], " << cppString(v->type.dims[a].str()) << ", " << dimExpr(v->type.dims[a]) << ");\n";
  }

  void declareBuffer(int b) {
    const Buffer &buf = p_.buffers[b];
    const Value *v = buf.value;
    os_ << "  ";
    switch (buf.storage) {
      case Storage::Input:
        os_ << "void *" << ptr(b) << " = const_cast<void *>(in.t[" << buf.input << "].data);";
        break;
      case Storage::Weight:
        os_ << "void *" << ptr(b) << " = const_cast<char *>(W + " << buf.offset << ");";
        break;
      case Storage::Arena:
        os_ << "void *" << ptr(b) << " = A + " << buf.offset << ";";
        break;
      case Storage::View:
        os_ << "void *" << ptr(b) << " = " << ptr(buf.root) << ";";
        break;
    }
    os_ << " const int64_t s" << b << "[" << std::max(1, buf.rank()) << "] = {";
    if (buf.pack) {
      for (size_t a = 0; a < buf.packedShape.size(); ++a)
        os_ << (a ? ", " : "") << buf.packedShape[a] << "LL";
    } else {
      for (size_t a = 0; a < v->type.rank(); ++a) os_ << (a ? ", " : "") << dimExpr(v->type.dims[a]);
    }
    if (buf.rank() == 0) os_ << "0";
    os_ << "};  // %" << v->name << ": " << v->type.str()
        << (buf.storage == Storage::View     ? " (view)"
            : buf.pack                       ? " (weight, packed for its kernel)"
            : buf.storage == Storage::Weight ? " (weight)"
                                             : "")
        << "\n";
  }

  void kernelCall(const Step &s) {
    const CompiledKernel &k = p_.kernels[s.kernel];
    std::vector<int> args = s.inputs;
    args.insert(args.end(), s.outputs.begin(), s.outputs.end());
    for (size_t i = 0; i < args.size(); ++i) {
      int b = args[i];
      os_ << "    halide_dimension_t hd" << i << "[" << std::max(1, rank(b)) << "];\n"
          << "    halide_buffer_t hb" << i << " = hbuf(" << ptr(b) << ", " << halideTypeExpr(k.argTypes.at(i))
          << ", " << rank(b) << ", s" << b << ", hd" << i << ");\n";
    }
    os_ << "    if (int e = " << k.fn << "(";
    for (size_t i = 0; i < args.size(); ++i) os_ << (i ? ", " : "") << "&hb" << i;
    os_ << ")) return kernel_error(" << cppString(describeOp(*s.op)) << ", e);\n";
  }

  // The call a runtime fallback registered for the op's kind writes (Fallback.h).
  void fallbackCall(const Step &s) {
    const Fallback *fb = fallbackFor(*s.op);
    check(fb && fb->emit, "internal: no runtime fallback for ", s.op->describe());
    FallbackCall c{*s.op,
                   s,
                   os_,
                   [this](int b) { return ptr(b); },
                   [this](int b) { return rb(b); },
                   "A + " + std::to_string(s.scratchOffset),
                   s.outputs.empty() ? -1 : s.outputs[0]};
    fb->emit(c);
  }

  const EmitInput &in_;
  const Program &p_;
  std::ostringstream &os_;
};

std::string ioTable(const std::vector<Value *> &vs) {
  std::ostringstream os;
  for (const Value *v : vs)
    os << "    {" << cppString(v->name) << ", DType::" << dtypeEnum(v->type.dtype) << ", " << v->type.rank()
       << ", " << cppString(shapeText(v->type)) << "},\n";
  return os.str();
}

// Where the streaming API keeps each per-frame encoding (--stream): a ring
// of F slots per encoding, then the window of F the rest reads, in the
// library's ring memory.
struct StreamLayout {
  struct Encoding {
    int frameOutput = 0, restInput = 0;  // its output of the frame part, input of the rest
    uint64_t bytes = 0;                  // one frame's
    uint64_t ringOffset = 0, windowOffset = 0;
    int64_t pre = 1, post = 1;  // the window as [pre][F][post] (FrameSplit::Window)
  };
  std::vector<Encoding> encodings;
  int64_t frames = 0;
  uint64_t ringBytes = 0;
  int imagesInput = -1;  // of the full model

  explicit StreamLayout(const EmitInput &in) {
    const FrameSplit &sp = in.stream->split;
    const Graph &frame = *sp.frame, &rest = *sp.rest;
    frames = sp.frames;
    check(frame.inputs.size() == 1, "--stream: the per-frame part reads ", frame.inputs.size(),
          " inputs; only the images input is supported");
    for (size_t i = 0; i < in.graph.inputs.size(); ++i)
      if (in.graph.inputs[i]->name == frame.inputs[0]->name) imagesInput = int(i);
    check(imagesInput >= 0, "internal: --stream: no model input ", frame.inputs[0]->name);
    check(rest.outputs.size() == in.graph.outputs.size(), "internal: --stream: the rest has ",
          rest.outputs.size(), " outputs, the model ", in.graph.outputs.size());
    for (size_t j = 0; j < rest.outputs.size(); ++j)
      check(rest.outputs[j]->name == in.graph.outputs[j]->name, "internal: --stream: output ", j,
            " of the rest is ", rest.outputs[j]->name, ", of the model ", in.graph.outputs[j]->name);
    for (const FrameSplit::Window &w : sp.windows) {
      Encoding e;
      e.frameOutput = e.restInput = -1;
      for (size_t j = 0; j < frame.outputs.size(); ++j)
        if (frame.outputs[j]->name == w.frameOutput) e.frameOutput = int(j);
      for (size_t i = 0; i < rest.inputs.size(); ++i)
        if (rest.inputs[i]->name == w.restInput) e.restInput = int(i);
      check(e.frameOutput >= 0 && e.restInput >= 0, "internal: --stream: window ", w.restInput, " not found");
      const TensorType &t = frame.outputs[e.frameOutput]->type;
      e.bytes = dtypeSize(t.dtype);
      for (const Dim &d : t.dims) {
        check(d.isConstant(), "--stream: the per-frame encoding %", w.frameOutput, " (", t.str(),
              ") has a dynamic dim; only static encodings are supported");
        e.bytes *= uint64_t(d.value());
      }
      e.pre = w.pre;
      e.post = w.post;
      encodings.push_back(e);
    }
    check(encodings.size() == frame.outputs.size(), "internal: --stream: ", frame.outputs.size(),
          " frame outputs, ", encodings.size(), " windows");
    for (Encoding &e : encodings) {
      e.ringOffset = ringBytes;
      ringBytes += uint64_t(frames) * alignUp(e.bytes);
    }
    for (Encoding &e : encodings) {
      e.windowOffset = ringBytes;
      ringBytes += alignUp(uint64_t(frames) * e.bytes);
    }
  }
};

// The memory the library takes, stated up front (as Glow's bundles do):
// everything is allocated at construction, none of it by run().
std::string memoryMap(const EmitInput &in) {
  const Program &p = in.program;
  std::ostringstream os;
  os << "  // Memory, at the compiled maxima of the dynamic dims. Everything is\n"
     << "  // allocated at construction; run() allocates nothing.\n"
     << "  //   weights: the weights file, read into the Model's own pages (or the\n"
     << "  //     embedded copy, used in place);\n"
     << "  //   arena: every intermediate value, planned;\n"
     << "  //   scratch: the kernels' temporaries, one slab per kernel thread and one\n"
     << "  //     per live Model, shared by the process's models;\n"
     << "  //   output_max_bytes(j): what out.into[j] needs at most.\n"
     << "  static constexpr size_t kWeightsBytes = " << in.weights.size() << ";\n";
  uint64_t arena = p.plan.arenaBytes, scratch = p.threadScratchBytes;
  size_t unbounded = p.unboundedScratch.size();
  for (const EmittedVariant &v : in.variants) {  // one variant runs, in the same arena and slabs
    arena = std::max(arena, v.program->plan.arenaBytes);
    scratch = std::max(scratch, v.program->threadScratchBytes);
    unbounded = std::max(unbounded, v.program->unboundedScratch.size());
  }
  if (in.stream)  // the parts run one at a time, in the same arena and slabs
    for (const Program *q : {&in.stream->frame, &in.stream->rest}) {
      arena = std::max(arena, q->plan.arenaBytes);
      scratch = std::max(scratch, q->threadScratchBytes);
      unbounded += q->unboundedScratch.size();
    }
  os << "  static constexpr size_t kArenaBytes = " << arena << ";\n"
     << "  static constexpr size_t kScratchBytesPerThread = " << scratch << ";\n";
  if (in.stream)
    os << "  //   ring: the encodings of the last kStreamFrames frames (push_frame),\n"
       << "  //     and the window step() assembles from them, oldest first.\n"
       << "  static constexpr size_t kRingBytes = " << StreamLayout(in).ringBytes << ";\n";
  if (unbounded)
    os << "  // (a lower bound: the scratch of " << unbounded
       << " kernel(s) has no static bound, so a first run may allocate)\n";
  return os.str();
}

// The streaming API's declarations in the Model class (--stream), or "".
std::string streamDeclarations(const EmitInput &in) {
  if (!in.stream) return "";
  StreamLayout l(in);
  const std::string images = in.graph.inputs[l.imagesInput]->name;
  std::ostringstream os;
  os << "  // Streaming (etac compile --stream). A camera stream runs the model on the\n"
     << "  // window of the last kStreamFrames frames, oldest first, at every tick; the\n"
     << "  // per-frame part of the model (its frame-separable prefix: the vision\n"
     << "  // encoder) runs once per frame instead of kStreamFrames times:\n"
     << "  //   push_frame(images): encodes one tick's camera images (input '" << images << "'\n"
     << "  //     with a frame axis of 1: " << shapeText(in.stream->split.frame->inputs[0]->type) << ")\n"
     << "  //     into the ring (kRingBytes), in place of the oldest frame once it is full;\n"
     << "  //   step(in, out): the rest of the model on the window of the pushed frames,\n"
     << "  //     oldest first, and in's other inputs (in.t[kInput_" << identifier(images) << "] is not\n"
     << "  //     read); out as for run(): the outputs equal run() on that window;\n"
     << "  //   reset(): forgets the pushed frames.\n"
     << "  // Before kStreamFrames frames were pushed, the oldest pushed frame stands in\n"
     << "  // for the missing ones: step() equals run() on a window that repeats the\n"
     << "  // first frame. step() before any push_frame() returns an error status. Both\n"
     << "  // check their arguments like run(), allocate nothing and share run()'s\n"
     << "  // arena: outputs are valid until the next run(), push_frame() or step().\n"
     << "  // A push_frame() that fails leaves the ring as it was.\n"
     << "  static constexpr int kStreamFrames = " << l.frames << ", kStreamImagesInput = " << l.imagesInput
     << ";\n"
     << "  Status push_frame(const Tensor &images);\n"
     << "  Status step(const Inputs &in, Outputs &out);\n"
     << "  void reset();\n\n";
  return os.str();
}

// The streaming API's definitions (--stream): the two parts' run bodies,
// then push_frame, step and reset over the ring.
std::string streamDefinitions(const EmitInput &in) {
  if (!in.stream) return "";
  StreamLayout l(in);
  const StreamParts &sp = *in.stream;
  CompileOptions opts = in.opts;
  opts.profile = false;  // the profile counts run()'s steps
  std::ostringstream os;
  for (auto [name, graph, program] : {std::tuple{"frame", sp.split.frame.get(), &sp.frame},
                                      std::tuple{"rest", sp.split.rest.get(), &sp.rest}}) {
    EmitInput part{*graph, *program, opts, in.halideTarget, {}, 0, nullptr, {}};
    os << "// The " << name << " part of the streaming form (run() of its own graph).\n"
       << "Status Model::run_" << name
       << "_part(const Tensor *in_t, Tensor *out_t, OutputBuffer *out_into) {\n"
       << "  if (!impl_->status) return impl_->status;\n"
       << "  const struct {\n    const Tensor *t;\n  } in{in_t};\n"
       << "  struct {\n    Tensor *t;\n    OutputBuffer *into;\n  } out{out_t, out_into};\n";
    RunWriter(part, os).write();
    os << "}\n\n";
  }
  const size_t ne = l.encodings.size();
  os << "// Each encoding: its bytes, its ring of kStreamFrames slots and its window\n"
     << "// ([pre][F][post] elements of elem bytes) in the ring memory.\n"
     << "namespace {\nstruct StreamEncoding {\n  int frame_output, rest_input;\n"
     << "  size_t bytes, ring_offset, window_offset;\n  int64_t pre, post;\n  size_t elem;\n};\n"
     << "const StreamEncoding kEncodings[] = {\n";
  for (const StreamLayout::Encoding &e : l.encodings)
    os << "    {" << e.frameOutput << ", " << e.restInput << ", " << e.bytes << "u, " << e.ringOffset << "u, "
       << e.windowOffset << "u, " << e.pre << "LL, " << e.post << "LL, "
       << dtypeSize(sp.split.frame->outputs[e.frameOutput]->type.dtype) << "u},\n";
  os << "};\nconstexpr int kNumEncodings = " << ne << ";\n"
     << "// The rest's inputs: the model input each is (-1: a window).\n"
     << "const int kRestInputOf[] = {";
  const Graph &rest = *sp.split.rest;
  for (const Value *v : rest.inputs) {
    int k = -1;
    for (size_t i = 0; i < in.graph.inputs.size(); ++i)
      if (in.graph.inputs[i]->name == v->name) k = int(i);
    os << k << ", ";
  }
  os << "};\nconst TensorInfo kRestInputs[] = {\n"
     << ioTable(rest.inputs) << "};\n"
     << "const int64_t kRestInputShapes[][8] = {\n";
  for (const Value *v : rest.inputs) {
    os << "    {";
    for (const Dim &d : v->type.dims) os << (d.isConstant() ? d.value() : 0) << "LL, ";
    os << "},\n";
  }
  os << "};\n}  // namespace\n\n"
     << "Status Model::push_frame(const Tensor &images) {\n"
     << "  if (!impl_->status) return impl_->status;\n"
     << "  // The frame's slot: the oldest's once the ring is full.\n"
     << "  const int64_t slot = impl_->pushed % kStreamFrames;\n"
     << "  Tensor out_t[kNumEncodings];\n  OutputBuffer into[kNumEncodings];\n"
     << "  for (int k = 0; k < kNumEncodings; ++k) {\n"
     << "    const StreamEncoding &e = kEncodings[k];\n"
     << "    into[e.frame_output] = {impl_->ring + e.ring_offset + size_t(slot) * e.bytes, e.bytes};\n  }\n"
     << "  // The outputs are copied into the slot only once the part succeeded.\n"
     << "  Status s = run_frame_part(&images, out_t, into);\n"
     << "  if (!s) return Status::error(\"push_frame: \" + s.message);\n"
     << "  ++impl_->pushed;\n  return Status();\n}\n\n"
     << "Status Model::step(const Inputs &in, Outputs &out) {\n"
     << "  if (!impl_->status) return impl_->status;\n"
     << "  if (impl_->pushed == 0) return Status::error(\"step() before any push_frame(): no frame to run "
        "on\");\n"
     << "  // The window, oldest first: frames pushed-F .. pushed-1, frame 0 standing\n"
     << "  // in for those before it; frame i sits in slot i % F.\n"
     << "  for (int64_t j = 0; j < kStreamFrames; ++j) {\n"
     << "    int64_t frame = impl_->pushed - kStreamFrames + j;\n    if (frame < 0) frame = 0;\n"
     << "    const int64_t slot = frame % kStreamFrames;\n"
     << "    for (int k = 0; k < kNumEncodings; ++k) {\n"
     << "      const StreamEncoding &e = kEncodings[k];\n"
     << "      const char *src = impl_->ring + e.ring_offset + size_t(slot) * e.bytes;\n"
     << "      char *dst = impl_->ring + e.window_offset;\n"
     << "      const size_t run = size_t(e.post) * e.elem;\n"
     << "      for (int64_t a = 0; a < e.pre; ++a)\n"
     << "        std::memcpy(dst + (size_t(a) * kStreamFrames + size_t(j)) * run, src + size_t(a) * run, "
        "run);\n"
     << "    }\n  }\n"
     << "  Tensor rin[" << rest.inputs.size() << "];\n"
     << "  for (int i = 0; i < " << rest.inputs.size() << "; ++i)\n"
     << "    if (kRestInputOf[i] >= 0) rin[i] = in.t[kRestInputOf[i]];\n"
     << "  for (int k = 0; k < kNumEncodings; ++k) {\n"
     << "    const StreamEncoding &e = kEncodings[k];\n"
     << "    const TensorInfo &info = kRestInputs[e.rest_input];\n"
     << "    rin[e.rest_input] = tensor(impl_->ring + e.window_offset, info.dtype, info.rank,\n"
     << "                               kRestInputShapes[e.rest_input], size_t(kStreamFrames) * e.bytes);\n  "
        "}\n"
     << "  Status s = run_rest_part(rin, out.t, out.into);\n"
     << "  if (!s) return Status::error(\"step: \" + s.message);\n  return s;\n}\n\n"
     << "void Model::reset() {\n  impl_->pushed = 0;\n}\n\n";
  return os.str();
}

// The library's variants; a program compiled for one target is one variant.
std::vector<EmittedVariant> variantsOf(const EmitInput &in) {
  if (!in.variants.empty()) return in.variants;
  return {EmittedVariant{"default", {}, in.halideTarget, &in.program}};
}

// run()'s body for each variant but the first (whose is run() itself).
std::string variantDeclarations(const EmitInput &in) {
  std::string r;
  std::vector<EmittedVariant> vs = variantsOf(in);
  if (vs.size() > 1) r = "  // run() of the other kernel variants (the first's is run()).\n";
  for (size_t v = 1; v < vs.size(); ++v)
    r += "  Status run_" + identifier(vs[v].name) + "(const Inputs &in, Outputs &out);\n";
  return r;
}

std::string joined(const std::vector<std::string> &v, const char *sep) {
  std::string r;
  for (const std::string &x : v) r += (r.empty() ? "" : sep) + x;
  return r;
}

std::string header(const EmitInput &in) {
  const std::string &n = in.opts.name;
  const Graph &g = in.graph;
  std::ostringstream os;
  os << "// " << n << ": inference library generated by etac from " << in.opts.source << ".\n"
     << "// Generated code: do not edit; recompile the model instead.\n"
     << "//\n"
     << "// Usage:\n"
     << "//   " << n << "::Model m(\"weights.bin\");   // or " << n << "::Model() with --embed-weights\n"
     << "//   if (!m.status()) { ... m.status().message ... }\n"
     << "//   " << n << "::Inputs in;  in.t[" << n << "::Model::input_index(\"" << g.inputs[0]->name
     << "\")] = {data, " << n << "::DType::...,  rank, {dims...}};\n"
     << "//   " << n << "::Outputs out;  " << n << "::Status s = m.run(in, out);\n"
     << "// Outputs point into the model's arena, valid until the next run(), unless\n"
     << "// out.into[j] names a buffer of the caller's: then output j is copied there.\n"
     << "// run() checks every argument and returns an error status instead of\n"
     << "// reading or writing outside them; it never allocates and never throws.\n"
     << "// A model runs one inference at a time (its arena is reused); separate\n"
     << "// Model objects may run concurrently from different threads.\n"
     << "#pragma once\n\n#include <cstddef>\n#include <cstdint>\n#include <string>\n\n"
     << "namespace " << n << " {\n\n"
     << embeddedText("paste/Types.inc") << "\n"
     << "constexpr int kNumInputs = " << g.inputs.size() << ", kNumOutputs = " << g.outputs.size() << ";\n";
  os << "// Input and output positions, by name.\nenum : int {";
  for (size_t i = 0; i < g.inputs.size(); ++i)
    os << (i ? ", " : " ") << "kInput_" << identifier(g.inputs[i]->name) << " = " << i;
  os << " };\nenum : int {";
  for (size_t i = 0; i < g.outputs.size(); ++i)
    os << (i ? ", " : " ") << "kOutput_" << identifier(g.outputs[i]->name) << " = " << i;
  os << " };\n\n"
     << "struct Inputs {\n  Tensor t[kNumInputs];\n};\n"
     << "// t[j]: output j after run(). into[j]: where to copy it (optional; run()\n"
     << "// refuses a buffer smaller than the output before computing anything).\n"
     << "struct Outputs {\n  Tensor t[kNumOutputs];\n  OutputBuffer into[kNumOutputs];\n};\n\n"
     << "class Model {\n public:\n"
     << "  // Reads the weights file written beside the library (weights.bin).\n"
     << "  explicit Model(const std::string &weights_path);\n"
     << "  // Uses the weights compiled into the library (etac compile --embed-weights).\n"
     << "  Model();\n  ~Model();\n  Model(const Model &) = delete;\n  Model &operator=(const Model &) = "
        "delete;\n\n"
     << "  // Whether construction succeeded (weights found and valid, arena allocated).\n"
     << "  const Status &status() const;\n"
     << "  // Checks the inputs (data present, dtype, rank, every dim, dynamic dims\n"
     << "  // within their range, bytes when given) and the output buffers, then\n"
     << "  // runs the model.\n"
     << "  Status run(const Inputs &in, Outputs &out);\n\n"
     << streamDeclarations(in) << "  // i out of range: a TensorInfo with name \"\" and rank -1.\n"
     << "  static const TensorInfo &input_info(int i);\n  static const TensorInfo &output_info(int i);\n"
     << "  // The bytes output j takes at the compiled maxima of the dynamic dims\n"
     << "  // (enough for out.into[j] whatever the inputs); 0 if j is out of range.\n"
     << "  static size_t output_max_bytes(int j);\n"
     << "  static int input_index(const char *name);   // -1 if unknown\n"
     << "  static int output_index(const char *name);\n"
     << "  // The dynamic dims, the smallest value the model allows and the maximum it\n"
     << "  // was compiled for (i out of range: nullptr and -1).\n"
     << "  static int num_dynamic_dims();\n  static const char *dynamic_dim_name(int i);\n"
     << "  static int64_t dynamic_dim_min(int i);\n  static int64_t dynamic_dim_max(int i);\n\n"
     << memoryMap(in) << "  size_t arena_bytes() const { return kArenaBytes; }\n"
     << "  // Threads of the kernels' thread pool (process-wide; 0: HL_NUM_THREADS or\n"
     << "  // the hardware's), resized once no run is in flight.\n"
     << "  void set_num_threads(int n);\n\n"
     << "  // Compiled with etac compile --profile: run() times every step, and\n"
     << "  // profile_report() lists the `top` kernels and steps by time per run\n"
     << "  // (with GFLOP/s where etac's cost model knows the op's FLOPs) since\n"
     << "  // construction or reset_profile(). Without --profile: \"\" and a no-op.\n"
     << "  static constexpr bool kProfiled = " << (in.opts.profile ? "true" : "false") << ";\n"
     << "  std::string profile_report(int top = 10) const;\n"
     << "  void reset_profile();\n\n"
     << "  // The kernel variants (etac compile --target T1,T2,...), best first, and the\n"
     << "  // one this model runs: chosen at construction, the best the CPU can run, or\n"
     << "  // the environment's ETAC_VARIANT=NAME; when the CPU can run none (or not the\n"
     << "  // forced one) status() says which features it lacks and variant() is \"\".\n"
     << "  static constexpr int kNumVariants = " << variantsOf(in).size() << ";\n"
     << "  static const char *variant_name(int i);  // nullptr if i is out of range\n"
     << "  const char *variant() const;\n\n"
     << "  // etac compile --precision: \"bf16\" when the products with constant\n"
     << "  // weights use bf16 weights and activations (fp32 accumulation).\n"
     << "  static constexpr const char *kPrecision = \"" << precisionName(in.opts.precision) << "\";\n\n"
     << " private:\n  struct Impl;\n  Impl *impl_;\n"
     << variantDeclarations(in)
     << (in.stream ? "  // The streaming form's two parts, over the caller's or the ring's tensors.\n"
                     "  Status run_frame_part(const Tensor *in_t, Tensor *out_t, OutputBuffer *out_into);\n"
                     "  Status run_rest_part(const Tensor *in_t, Tensor *out_t, OutputBuffer *out_into);\n"
                   : "")
     << "};\n\n}  // namespace " << n << "\n";
  return os.str();
}

std::string cHeader(const EmitInput &in) {
  const std::string &n = in.opts.name;
  std::ostringstream os;
  os << "/* " << n << ": C API of the inference library generated by etac. Inputs and\n"
     << "   outputs are in the order of " << n << "_input_name / " << n << "_output_name; input\n"
     << "   dtypes must be the declared ones. Every call checks its arguments and\n"
     << "   returns non-zero with a message in " << n << "_error() instead of crashing. */\n"
     << "#pragma once\n#include <stddef.h>\n#include <stdint.h>\n\n#ifdef __cplusplus\nextern \"C\" "
        "{\n#endif\n\n"
     << "typedef struct " << n << "_model " << n << "_model;\n\n"
     << "/* weights_path NULL: the embedded weights. NULL only when out of memory;\n"
     << "   otherwise check " << n << "_error() (\"\" when the model is ready). */\n"
     << n << "_model *" << n << "_create(const char *weights_path);\n"
     << "void " << n << "_destroy(" << n << "_model *m);\n"
     << "/* The last error, or \"\" if none. */\n"
     << "const char *" << n << "_error(const " << n << "_model *m);\n"
     << "/* 0 on success. input_shapes[i] has the rank of input i; output_shapes[j]\n"
     << "   receives up to 8 dims of output j. */\n"
     << "int " << n << "_run(" << n
     << "_model *m, const void *const *inputs, const int64_t *const *input_shapes,\n"
     << "        const void **outputs, int64_t (*output_shapes)[8]);\n"
     << "/* The same, with byte counts: input_bytes[i] is the size of inputs[i]\n"
     << "   (refused if smaller than its shape needs), and output j is copied into\n"
     << "   outputs[j], which has output_bytes[j] bytes (refused before anything is\n"
     << "   computed if too small; " << n << "_output_max_bytes(j) is always enough). */\n"
     << "int " << n << "_run_into(" << n
     << "_model *m, const void *const *inputs, const size_t *input_bytes,\n"
     << "             const int64_t *const *input_shapes, void *const *outputs, const size_t *output_bytes,\n"
     << "             int64_t (*output_shapes)[8]);\n"
     << "int " << n << "_num_inputs(void);\nint " << n << "_num_outputs(void);\n"
     << "/* NULL if i is out of range. */\n"
     << "const char *" << n << "_input_name(int i);\nconst char *" << n << "_output_name(int i);\n"
     << "size_t " << n << "_output_max_bytes(int j);\n"
     << "size_t " << n << "_arena_bytes(void);\n"
     << "void " << n << "_set_num_threads(int n);\n";
  if (in.stream)
    os << "\n/* Streaming (compiled with --stream; see Model::push_frame in " << n << ".h).\n"
       << "   push_frame: one tick's camera images (input '"
       << in.graph.inputs[StreamLayout(in).imagesInput]->name
       << "' with a frame axis of 1), shape of its rank.\n"
       << "   step: as " << n << "_run, on the window of the pushed frames; the images input\n"
       << "   is not read (its entries may be NULL). Before any push_frame: non-zero. */\n"
       << "int " << n << "_push_frame(" << n << "_model *m, const void *images, const int64_t *shape);\n"
       << "int " << n << "_step(" << n
       << "_model *m, const void *const *inputs, const int64_t *const *input_shapes,\n"
       << "         const void **outputs, int64_t (*output_shapes)[8]);\n"
       << "void " << n << "_reset(" << n << "_model *m);\n";
  os << "\n#ifdef __cplusplus\n}\n#endif\n";
  return os.str();
}

std::string source(const EmitInput &in) {
  const std::string &n = in.opts.name;
  const Program &p = in.program;
  const Graph &g = in.graph;
  std::ostringstream os;
  os << "// " << n << ": generated by etac (target " << in.halideTarget << "). One call per lowered op,\n"
     << "// in the graph's order, each under a comment naming the IR op it came from.\n"
     << "#include \"" << n << ".h\"\n#include \"" << n << "_c.h\"\n\n"
     << "#include <fcntl.h>\n#include <sys/mman.h>\n#include <sys/stat.h>\n#include <unistd.h>\n"
     << "#if defined(__x86_64__) || defined(__i386__)\n#include <cpuid.h>\n"
     << "#elif defined(__aarch64__) && defined(__linux__)\n#include <sys/auxv.h>\n#endif\n\n"
     << "#include <cstdio>\n#include <cstdlib>\n#include <cstring>\n#include <mutex>\n#include "
        "<new>\n#include <shared_mutex>\n"
     << (in.opts.profile ? "#include <algorithm>\n#include <chrono>\n#include <vector>\n" : "") << "\n"
     << "#include \"HalideRuntime.h\"\n#include \"etac/runtime/Weights.h\"\n#include "
        "\"etac/runtime/Fallbacks.h\"\n"
     << "#include \"etac/runtime/Ilsa.h\"\n#include \"etac/runtime/Pages.h\"\n#include "
        "\"etac/runtime/Parallel.h\"\n#include \"etac/runtime/Scratch.h\"\n#include "
        "\"etac/runtime/ThreadPool.h\"\n\n";
  os << "// The Halide kernels (kernels/*.o), one per distinct kernel key.\nextern \"C\" {\n";
  const std::vector<EmittedVariant> variants = variantsOf(in);
  std::vector<const Program *> programs;
  for (const EmittedVariant &v : variants) programs.push_back(v.program);
  if (in.stream) programs.insert(programs.end(), {&in.stream->frame, &in.stream->rest});
  for (const Program *q : programs)
    for (const CompiledKernel &k : q->kernels) {
      os << "int " << k.fn << "(";
      for (size_t i = 0; i < k.argTypes.size(); ++i) os << (i ? ", " : "") << "halide_buffer_t *";
      os << ");  // " << k.kernel.key << "\n";
    }
  if (in.opts.embedWeights)
    os << "extern const uint64_t " << n << "_embedded_weights[];  // src/" << n << "_weights.cpp\n";
  os << "}\n\nnamespace " << n << " {\n\nnamespace {\n\n"
     << "constexpr uint64_t kWeightsFileBytes = " << in.weights.size() << ";\n"
     << "constexpr uint64_t kWeightsFingerprint = " << in.fingerprint << "ULL;\n"
     << "const TensorInfo kInputs[] = {\n"
     << ioTable(g.inputs) << "};\n"
     << "const TensorInfo kOutputs[] = {\n"
     << ioTable(g.outputs) << "};\n"
     << "const char *const kDimNames[] = {";
  for (const std::string &s : p.symbols) os << cppString(s) << ", ";
  os << "nullptr};\nconst size_t kOutputMaxBytes[] = {";
  for (const Value *v : g.outputs) {
    uint64_t bytes = dtypeSize(v->type.dtype);
    for (const Dim &d : v->type.dims) {
      int64_t e = d.constantPart();
      for (const auto &[sym, c] : d.terms()) e += c * p.maxDims.at(sym);
      bytes *= uint64_t(std::max<int64_t>(0, e));
    }
    os << bytes << "u, ";
  }
  os << "0};\nconst int64_t kDimMax[] = {";
  for (const std::string &s : p.symbols) os << p.maxDims.at(s) << ", ";
  os << "0};\nconst int64_t kDimMin[] = {";
  for (const std::string &s : p.symbols) os << p.minDims.at(s) << ", ";
  os << "0};\nconstexpr int kNumDims = " << p.symbols.size() << ";\n"
     << "const void *const kEmbeddedWeights = "
     << (in.opts.embedWeights ? n + "_embedded_weights" : "nullptr") << ";\n";
  os << "// The kernel variants, best first, and the CPU features each may use.\n"
     << "constexpr int kNumVariants = " << variants.size() << ";\nconst char *const kVariantNames[] = {";
  for (const EmittedVariant &v : variants) os << cppString(v.name) << ", ";
  os << "};\nconst char *const kVariantNeeds[] = {";
  for (const EmittedVariant &v : variants) os << cppString(joined(v.needs, ",")) << ", ";
  os << "};\n\n";
  // What is the same for every model is in codegen/library/, included here.
  if (in.opts.profile) {
    std::vector<std::string> described;
    for (const Step &s : p.steps) described.push_back(describeOp(*s.op));
    os << profileTables(p, described) << "\n#include \"etac_lib/Profile.inc\"\n\n";
  }
  os << "#include \"etac_lib/Support.inc\"\n#include \"etac_lib/CpuFeatures.inc\"\n\n}  // namespace\n\n"
     << "#define ETAC_PROFILED " << (in.opts.profile ? 1 : 0) << "\n"
     << (in.stream ? "#define ETAC_STREAM 1\n" : "") << "#include \"etac_lib/Model.inc\"\n\n"
     << "Status Model::run(const Inputs &in, Outputs &out) {\n"
     << "  if (!impl_->status) return impl_->status;\n";
  if (variants.size() > 1) {
    os << "  // The variant chosen at construction (CpuFeatures.inc); this body is " << variants[0].name
       << "'s.\n  switch (impl_->variant) {\n";
    for (size_t v = 1; v < variants.size(); ++v)
      os << "    case " << v << ":\n      return run_" << identifier(variants[v].name) << "(in, out);\n";
    os << "    default:\n      break;\n  }\n";
  }
  RunWriter(in, os).write();
  os << "}\n\n";
  for (size_t v = 1; v < variants.size(); ++v) {
    EmitInput other{in.graph, *variants[v].program, in.opts, variants[v].halideTarget, {}, 0, nullptr, {}};
    os << "// run() with the " << variants[v].name << " kernels (" << variants[v].halideTarget << ").\n"
       << "Status Model::run_" << identifier(variants[v].name) << "(const Inputs &in, Outputs &out) {\n";
    RunWriter(other, os).write();
    os << "}\n\n";
  }
  os << streamDefinitions(in) << "}  // namespace " << n << "\n\n";
  // The C API over the class (Model is not movable: held by pointer). Every
  // pointer argument is checked: C callers get an error code, not a crash.
  os << "struct " << n << "_model {\n  " << n << "::Model *model;\n  std::string error;\n};\n\n"
     << "namespace {\n"
     << "int run_c(" << n << "_model *m, const void *const *inputs, const size_t *input_bytes,\n"
     << "          const int64_t *const *input_shapes, void *const *outputs, const size_t *output_bytes,\n"
     << "          const void **output_data, int64_t (*output_shapes)[8]) {\n"
     << "  if (!m) return 1;\n"
     << "  if (!inputs || !input_shapes || !output_shapes) {\n"
     << "    m->error = \"" << n << "_run: inputs, input_shapes and output_shapes must not be NULL\";\n"
     << "    return 1;\n  }\n"
     << "  " << n << "::Inputs in;\n"
     << "  for (int i = 0; i < " << n << "::kNumInputs; ++i) {\n"
     << "    const " << n << "::TensorInfo &info = " << n << "::Model::input_info(i);\n"
     << "    if (!input_shapes[i]) {\n"
     << "      m->error = std::string(\"" << n
     << "_run: the shape of input '\") + info.name + \"' is NULL\";\n"
     << "      return 1;\n    }\n"
     << "    in.t[i].data = inputs[i];\n    in.t[i].dtype = info.dtype;\n    in.t[i].rank = info.rank;\n"
     << "    in.t[i].bytes = input_bytes ? input_bytes[i] : 0;\n"
     << "    for (int a = 0; a < info.rank; ++a) in.t[i].shape[a] = input_shapes[i][a];\n  }\n"
     << "  " << n << "::Outputs out;\n"
     << "  for (int j = 0; outputs && j < " << n << "::kNumOutputs; ++j) {\n"
     << "    out.into[j].data = outputs[j];\n    out.into[j].bytes = output_bytes ? output_bytes[j] : 0;\n  "
        "}\n"
     << "  " << n << "::Status s = m->model->run(in, out);\n"
     << "  if (!s) {\n    m->error = s.message;\n    return 1;\n  }\n"
     << "  m->error.clear();\n"
     << "  for (int j = 0; j < " << n << "::kNumOutputs; ++j) {\n"
     << "    if (output_data) output_data[j] = out.t[j].data;\n"
     << "    for (int a = 0; a < out.t[j].rank; ++a) output_shapes[j][a] = out.t[j].shape[a];\n  }\n"
     << "  return 0;\n}\n}  // namespace\n\n"
     << "extern \"C\" {\n"
     << n << "_model *" << n << "_create(const char *weights_path) {\n"
     << "  auto *m = new (std::nothrow) " << n << "_model;\n  if (!m) return nullptr;\n"
     << "  m->model = weights_path ? new " << n << "::Model(weights_path) : new " << n << "::Model();\n"
     << "  m->error = m->model->status().message;\n  return m;\n}\n"
     << "void " << n << "_destroy(" << n
     << "_model *m) {\n  if (!m) return;\n  delete m->model;\n  delete m;\n}\n"
     << "const char *" << n << "_error(const " << n << "_model *m) {\n"
     << "  return m ? m->error.c_str() : \"" << n << ": the model handle is NULL\";\n}\n"
     << "int " << n << "_run(" << n
     << "_model *m, const void *const *inputs, const int64_t *const *input_shapes,\n"
     << "        const void **outputs, int64_t (*output_shapes)[8]) {\n"
     << "  if (m && !outputs) {\n    m->error = \"" << n
     << "_run: outputs must not be NULL\";\n    return 1;\n  }\n"
     << "  return run_c(m, inputs, nullptr, input_shapes, nullptr, nullptr, outputs, output_shapes);\n}\n"
     << "int " << n << "_run_into(" << n
     << "_model *m, const void *const *inputs, const size_t *input_bytes,\n"
     << "             const int64_t *const *input_shapes, void *const *outputs, const size_t *output_bytes,\n"
     << "             int64_t (*output_shapes)[8]) {\n"
     << "  if (m && (!input_bytes || !outputs || !output_bytes)) {\n"
     << "    m->error = \"" << n << "_run_into: input_bytes, outputs and output_bytes must not be NULL\";\n"
     << "    return 1;\n  }\n"
     << "  return run_c(m, inputs, input_bytes, input_shapes, outputs, output_bytes, nullptr, "
        "output_shapes);\n}\n"
     << "int " << n << "_num_inputs(void) { return " << n << "::kNumInputs; }\n"
     << "int " << n << "_num_outputs(void) { return " << n << "::kNumOutputs; }\n"
     << "const char *" << n << "_input_name(int i) {\n"
     << "  return i >= 0 && i < " << n << "::kNumInputs ? " << n
     << "::Model::input_info(i).name : nullptr;\n}\n"
     << "const char *" << n << "_output_name(int i) {\n"
     << "  return i >= 0 && i < " << n << "::kNumOutputs ? " << n
     << "::Model::output_info(i).name : nullptr;\n}\n"
     << "size_t " << n << "_output_max_bytes(int j) { return " << n << "::Model::output_max_bytes(j); }\n"
     << "size_t " << n << "_arena_bytes(void) { return " << n << "::Model::kArenaBytes; }\n"
     << "void " << n << "_set_num_threads(int n) {\n"
     << "  " << n << "::setKernelThreads(n);\n"
     << "}\n";
  if (in.stream) {
    const std::string M = n + "::Model";
    os << "int " << n << "_push_frame(" << n << "_model *m, const void *images, const int64_t *shape) {\n"
       << "  if (!m) return 1;\n"
       << "  if (!shape) {\n    m->error = \"" << n
       << "_push_frame: shape must not be NULL\";\n    return 1;\n  }\n"
       << "  const " << n << "::TensorInfo &info = " << M << "::input_info(" << M
       << "::kStreamImagesInput);\n"
       << "  " << n << "::Tensor t;\n  t.data = images;\n  t.dtype = info.dtype;\n  t.rank = info.rank;\n"
       << "  for (int a = 0; a < info.rank; ++a) t.shape[a] = shape[a];\n"
       << "  " << n << "::Status s = m->model->push_frame(t);\n"
       << "  m->error = s ? std::string() : s.message;\n  return s ? 0 : 1;\n}\n"
       << "int " << n << "_step(" << n
       << "_model *m, const void *const *inputs, const int64_t *const *input_shapes,\n"
       << "         const void **outputs, int64_t (*output_shapes)[8]) {\n"
       << "  if (!m) return 1;\n"
       << "  if (!inputs || !input_shapes || !outputs || !output_shapes) {\n"
       << "    m->error = \"" << n
       << "_step: inputs, input_shapes, outputs and output_shapes must not be NULL\";\n"
       << "    return 1;\n  }\n"
       << "  " << n << "::Inputs in;\n"
       << "  for (int i = 0; i < " << n << "::kNumInputs; ++i) {\n"
       << "    if (i == " << M << "::kStreamImagesInput) continue;\n"
       << "    const " << n << "::TensorInfo &info = " << M << "::input_info(i);\n"
       << "    if (!input_shapes[i]) {\n"
       << "      m->error = std::string(\"" << n
       << "_step: the shape of input '\") + info.name + \"' is NULL\";\n"
       << "      return 1;\n    }\n"
       << "    in.t[i].data = inputs[i];\n    in.t[i].dtype = info.dtype;\n    in.t[i].rank = info.rank;\n"
       << "    for (int a = 0; a < info.rank; ++a) in.t[i].shape[a] = input_shapes[i][a];\n  }\n"
       << "  " << n << "::Outputs out;\n"
       << "  " << n << "::Status s = m->model->step(in, out);\n"
       << "  if (!s) {\n    m->error = s.message;\n    return 1;\n  }\n"
       << "  m->error.clear();\n"
       << "  for (int j = 0; j < " << n << "::kNumOutputs; ++j) {\n"
       << "    outputs[j] = out.t[j].data;\n"
       << "    for (int a = 0; a < out.t[j].rank; ++a) output_shapes[j][a] = out.t[j].shape[a];\n  }\n"
       << "  return 0;\n}\n"
       << "void " << n << "_reset(" << n << "_model *m) {\n  if (m) m->model->reset();\n}\n";
  }
  os << "}\n";
  return os.str();
}

// Names the model for the runner (codegen/library/Runner.cpp), which is the
// same file for every model.
std::string runnerModel(const EmitInput &in) {
  const std::string &n = in.opts.name;
  return "// Names the model for etac_lib/Runner.cpp (generated by etac).\n#pragma once\n#include \"" + n +
         ".h\"\nnamespace etac_model = " + n + ";\n#define ETAC_MODEL_NAME \"" + n +
         "\"\n#define ETAC_MODEL_EMBEDDED_WEIGHTS " + (in.opts.embedWeights ? "1" : "0") + "\n" +
         "#define ETAC_MODEL_STREAM " + (in.stream ? "1" : "0") + "\n";
}

}  // namespace

std::string cppString(const std::string &s) {
  std::string r = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') r += '\\';
    if (c == '\n') {
      r += "\\n";
      continue;
    }
    r += c;
  }
  return r + "\"";
}

std::string cppDouble(double x) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return buf;
}

std::string identifier(const std::string &name) {
  std::string r;
  for (char c : name) r += std::isalnum(static_cast<unsigned char>(c)) ? c : '_';
  if (r.empty() || std::isdigit(static_cast<unsigned char>(r[0]))) r = "_" + r;
  return r;
}

void buildWeights(const Program &p, std::vector<unsigned char> &file, uint64_t &fingerprint) {
  buildWeights(std::vector<const Program *>{&p}, p.weightBytes, file, fingerprint);
}

void buildWeights(const std::vector<const Program *> &ps, uint64_t payloadBytes,
                  std::vector<unsigned char> &file, uint64_t &fingerprint) {
  file.assign(rt::kWeightsHeaderBytes + alignUp(payloadBytes), 0);
  std::set<std::pair<uint64_t, uint64_t>> written;  // offset, bytes: a shared weight is written once
  for (const Program *p : ps)
    for (const Buffer &b : p->buffers)
      if (b.storage == Storage::Weight && written.insert({b.offset, b.maxBytes}).second) {
        const Tensor *t = constantOf(b.value);
        Tensor packed = b.pack ? b.pack(*t) : Tensor();
        if (b.pack) t = &packed;
        check(b.offset + t->nbytes() <= file.size(), "internal: weight %", b.value->name,
              " past weights.bin's end");
        if (t->nbytes()) std::memcpy(file.data() + b.offset, t->raw(), t->nbytes());
      }
  fingerprint = rt::checksum(file.data() + rt::kWeightsHeaderBytes, file.size() - rt::kWeightsHeaderBytes);
  rt::writeWeightsHeader(file.data(), file.size(), fingerprint);
}

void emitSources(const std::string &dir, const EmitInput &in) {
  const std::string &n = in.opts.name;
  writeFile(dir + "/include/" + n + ".h", header(in));
  writeFile(dir + "/include/" + n + "_c.h", cHeader(in));
  writeFile(dir + "/src/" + n + ".cpp", source(in));
  writeFile(dir + "/src/etac_model.h", runnerModel(in));
}

void emitWeights(const std::string &dir, const EmitInput &in) {
  if (!in.opts.embedWeights) {
    writeFile(dir + "/weights.bin", std::string(in.weights.begin(), in.weights.end()));
    return;
  }
  // As 8-byte words: a fifth of the text of a byte list, and quicker to compile.
  std::ostringstream os;
  os << "// The weights of " << in.opts.name
     << ", embedded by etac compile --embed-weights.\n#include <cstdint>\n\n"
     << "extern \"C\" alignas(64) const uint64_t " << in.opts.name << "_embedded_weights[] = {\n";
  for (size_t i = 0; i < in.weights.size(); i += 8) {
    uint64_t w = 0;
    std::memcpy(&w, in.weights.data() + i, 8);
    os << "0x" << std::hex << w << std::dec << "u,";
    if (i % 64 == 56) os << "\n";
  }
  os << "};\n";
  writeFile(dir + "/src/" + in.opts.name + "_weights.cpp", os.str());
}

}  // namespace etac::codegen
