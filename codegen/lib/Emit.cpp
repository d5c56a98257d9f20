// The generated C++: a model class whose run() is one call per lowered step,
// each with a comment naming the IR op it came from, over buffers whose
// shapes are computed from the dynamic dims read off the input shapes.
#include "Emit.h"

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "Fallback.h"
#include "Profile.h"
#include "etac/ir/Error.h"
#include "etac/runtime/Weights.h"

namespace fs = std::filesystem;

namespace etac::codegen {

namespace {

void writeFile(const std::string &path, const std::string &text) {
  fs::create_directories(fs::path(path).parent_path());
  std::ofstream f(path, std::ios::binary);
  f << text;
  check(bool(f), path, ": write failed");
}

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

// The memory the library takes, stated up front (as Glow's bundles do):
// everything is allocated at construction, none of it by run().
std::string memoryMap(const EmitInput &in) {
  const Program &p = in.program;
  std::ostringstream os;
  os << "  // Memory, at the compiled maxima of the dynamic dims. Everything is\n"
     << "  // allocated (or mapped) at construction; run() allocates nothing.\n"
     << "  //   weights: the mapped weights file (or the embedded copy);\n"
     << "  //   arena: every intermediate value, planned;\n"
     << "  //   scratch: the kernels' temporaries, one slab per kernel thread and one\n"
     << "  //     per live Model, shared by the process's models;\n"
     << "  //   output_max_bytes(j): what out.into[j] needs at most.\n"
     << "  static constexpr size_t kWeightsBytes = " << in.weights.size() << ";\n"
     << "  static constexpr size_t kArenaBytes = " << p.plan.arenaBytes << ";\n"
     << "  static constexpr size_t kScratchBytesPerThread = " << p.threadScratchBytes << ";\n";
  if (!p.unboundedScratch.empty())
    os << "  // (a lower bound: the scratch of " << p.unboundedScratch.size()
       << " kernel(s) has no static bound, so a first run may allocate)\n";
  return os.str();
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
     << "enum class DType : int { f32, f64, f16, bf16, i8, i16, i32, i64, u8, u16, u32, u64, boolean };\n"
     << "const char *dtype_name(DType t);\n\n"
     << "// A dense row-major tensor the caller owns. bytes: the size of the memory\n"
     << "// at data; 0 = unknown (then the shape is trusted).\n"
     << "struct Tensor {\n  const void *data = nullptr;\n  DType dtype = DType::f32;\n  int rank = 0;\n"
     << "  int64_t shape[8] = {};\n  size_t bytes = 0;\n};\n\n"
     << "// Memory of the caller's an output is copied into.\n"
     << "struct OutputBuffer {\n  void *data = nullptr;\n  size_t bytes = 0;\n};\n\n"
     << "struct Status {\n  bool ok = true;\n  std::string message;  // what is wrong, when !ok\n"
     << "  explicit operator bool() const { return ok; }\n"
     << "  static Status error(std::string m) { return {false, std::move(m)}; }\n};\n\n"
     << "// An input or output: name, dtype, rank, shape with symbolic dims (\"[1,text_len+96,128]\").\n"
     << "struct TensorInfo {\n  const char *name;\n  DType dtype;\n  int rank;\n  const char *shape;\n};\n\n"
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
     << "  // Maps the weights file written beside the library (weights.bin).\n"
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
     << "  // i out of range: a TensorInfo with name \"\" and rank -1.\n"
     << "  static const TensorInfo &input_info(int i);\n  static const TensorInfo &output_info(int i);\n"
     << "  // The bytes output j takes at the compiled maxima of the dynamic dims\n"
     << "  // (enough for out.into[j] whatever the inputs); 0 if j is out of range.\n"
     << "  static size_t output_max_bytes(int j);\n"
     << "  static int input_index(const char *name);   // -1 if unknown\n"
     << "  static int output_index(const char *name);\n"
     << "  // The dynamic dims, the smallest value the model allows and the maximum it was compiled for.\n"
     << "  static int num_dynamic_dims();\n  static const char *dynamic_dim_name(int i);\n"
     << "  static int64_t dynamic_dim_min(int i);\n  static int64_t dynamic_dim_max(int i);\n\n"
     << memoryMap(in) << "  size_t arena_bytes() const { return kArenaBytes; }\n"
     << "  // Threads of the kernels' thread pool (process-wide).\n"
     << "  void set_num_threads(int n);\n\n"
     << "  // Compiled with etac compile --profile: run() times every step, and\n"
     << "  // profile_report() lists the `top` kernels and steps by time per run\n"
     << "  // (with GFLOP/s where etac's cost model knows the op's FLOPs) since\n"
     << "  // construction or reset_profile(). Without --profile: \"\" and a no-op.\n"
     << "  static constexpr bool kProfiled = " << (in.opts.profile ? "true" : "false") << ";\n"
     << "  std::string profile_report(int top = 10) const;\n"
     << "  void reset_profile();\n\n"
     << " private:\n  struct Impl;\n  Impl *impl_;\n};\n\n}  // namespace " << n << "\n";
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
     << "void " << n << "_set_num_threads(int n);\n\n#ifdef __cplusplus\n}\n#endif\n";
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
     << "#include <fcntl.h>\n#include <sys/mman.h>\n#include <sys/stat.h>\n#include <unistd.h>\n\n"
     << "#include <cstdio>\n#include <cstdlib>\n#include <cstring>\n#include <mutex>\n#include <new>\n"
     << (in.opts.profile ? "#include <algorithm>\n#include <chrono>\n#include <vector>\n" : "") << "\n"
     << "#include \"HalideRuntime.h\"\n#include \"etac/runtime/Weights.h\"\n#include "
        "\"etac/runtime/Fallbacks.h\"\n"
     << "#include \"etac/runtime/Ilsa.h\"\n#include \"etac/runtime/Scratch.h\"\n\n";
  os << "// The Halide kernels (kernels/*.o), one per distinct kernel key.\nextern \"C\" {\n";
  for (const CompiledKernel &k : p.kernels) {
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
  os << "0};\n\n";
  if (in.opts.profile) {
    std::vector<std::string> described;
    for (const Step &s : p.steps) described.push_back(describeOp(*s.op));
    os << profileTables(p, described) << "\n";
  }
  os << R"GEN(// Halide's view of a dense row-major buffer: dim 0 is the innermost axis.
[[maybe_unused]] halide_buffer_t hbuf(void *data, halide_type_t type, int rank, const int64_t *shape, halide_dimension_t *dims) {
  int64_t stride = 1;
  for (int i = 0; i < rank; ++i) {
    int64_t extent = shape[rank - 1 - i];
    dims[i] = halide_dimension_t(0, int32_t(extent), int32_t(stride));
    stride *= extent;
  }
  halide_buffer_t b{};
  b.host = static_cast<uint8_t *>(data);
  b.type = type;
  b.dimensions = rank;
  b.dim = dims;
  return b;
}

[[maybe_unused]] etac::rt::Buf rb(void *data, int rank, const int64_t *shape, size_t elemSize) {
  etac::rt::Buf b;
  b.data = data;
  b.rank = rank;
  for (int i = 0; i < rank; ++i) b.shape[i] = shape[i];
  b.elemSize = elemSize;
  return b;
}

[[maybe_unused]] Tensor tensor(const void *data, DType dtype, int rank, const int64_t *shape, size_t bytes) {
  Tensor t;
  t.data = data;
  t.dtype = dtype;
  t.rank = rank;
  for (int i = 0; i < rank; ++i) t.shape[i] = shape[i];
  t.bytes = bytes;
  return t;
}

// A tensor of zero elements may come without data.
[[maybe_unused]] bool empty_shape(const Tensor &t) {
  for (int i = 0; i < t.rank && i < 8; ++i)
    if (t.shape[i] == 0) return true;
  return false;
}

[[maybe_unused]] Status bytes_error(const char *what, const char *name, size_t got, size_t need) {
  return Status::error(std::string(what) + " '" + name + "' has " + std::to_string(got) + " bytes, its shape needs " +
                       std::to_string(need));
}

[[maybe_unused]] Status dim_error(const char *input, int axis, int64_t got, const char *expected, int64_t want) {
  return Status::error(std::string("input '") + input + "' has dim " + std::to_string(axis) + " = " +
                       std::to_string(got) + ", expected " + expected + " = " + std::to_string(want));
}

// Halide's own message for a failing kernel (its default handler would
// abort the process): kept here and reported as the run's Status.
std::mutex g_halide_error_mu;
char g_halide_error[512];

extern "C" void etac_halide_error(void *, const char *msg) {
  std::lock_guard<std::mutex> lock(g_halide_error_mu);
  std::snprintf(g_halide_error, sizeof g_halide_error, "%s", msg ? msg : "");
}

[[maybe_unused]] Status kernel_error(const char *op, int code) {
  std::string why;
  {
    std::lock_guard<std::mutex> lock(g_halide_error_mu);
    why = g_halide_error;
    g_halide_error[0] = 0;
  }
  while (!why.empty() && (why.back() == '\n' || why.back() == ' ')) why.pop_back();
  return Status::error(std::string("kernel for ") + op + " failed with Halide error " + std::to_string(code) +
                       (why.empty() ? "" : ": " + why));
}

}  // namespace

const char *dtype_name(DType t) {
  static const char *const names[] = {"f32", "f64", "f16", "bf16", "i8", "i16", "i32", "i64", "u8", "u16", "u32", "u64", "bool"};
  return names[static_cast<int>(t)];
}

struct Model::Impl {
  // The kernels' temporaries come from per-thread slabs, not the heap
  // (runtime/include/etac/runtime/Scratch.h); process-wide, idempotent.
  // The slabs are sized here, for the largest legal input; the kernels'
  // thread pool is started here too (a thread's creation allocates).
  Impl() {
    halide_set_custom_malloc(etac::rt::scratchAlloc);
    halide_set_custom_free(etac::rt::scratchFree);
    halide_set_error_handler(etac_halide_error);
    etac::rt::scratchAttach(kScratchBytesPerThread, etac::rt::defaultKernelThreads());
    startThreadPool();
  }
  ~Impl() { etac::rt::scratchDetach(); }
  static void startThreadPool() {
    static std::once_flag once;
    std::call_once(once, [] {
      halide_do_par_for(nullptr, [](void *, int, uint8_t *) { return 0; }, 0, 4 * etac::rt::defaultKernelThreads(), nullptr);
    });
  }

  Status status;
  char *arena = nullptr;
  const char *weights = nullptr;
  void *map = nullptr;  // the mapped weights file, if any
  size_t mapBytes = 0;
)GEN" << (in.opts.profile ? "  ProfileData prof;  // --profile: time per step\n" : "")
     << R"GEN(

  // The header, then every byte of the payload (runtime/.../Weights.h), read
  // once here so run() never sees bad weights.
  bool checkWeights(const char *w, uint64_t size) {
    std::string why = etac::rt::checkWeightsFile(reinterpret_cast<const unsigned char *>(w), size, kWeightsFileBytes,
                                                 kWeightsFingerprint);
    if (!why.empty()) return fail(why);
    weights = w;
    return true;
  }
  bool fail(const std::string &what) {
    status = Status::error("the weights file " + what);
    return false;
  }
  bool allocateArena() {
    void *p = nullptr;
    if (posix_memalign(&p, 64, kArenaBytes ? kArenaBytes : 64) != 0) {
      status = Status::error("cannot allocate the arena (" + std::to_string(kArenaBytes) + " bytes)");
      return false;
    }
    arena = static_cast<char *>(p);
    return true;
  }
};

Model::Model(const std::string &weights_path) : impl_(new Impl) {
  int fd = open(weights_path.c_str(), O_RDONLY);
  struct stat st;
  if (fd < 0 || fstat(fd, &st) != 0) {
    impl_->status = Status::error(weights_path + ": cannot open the weights file");
    if (fd >= 0) close(fd);
    return;
  }
  size_t size = static_cast<size_t>(st.st_size);
  if (size < 64) {  // shorter than the header (mmap of an empty file fails)
    close(fd);
    impl_->checkWeights("", size);
    impl_->status.message = weights_path + ": " + impl_->status.message;
    return;
  }
  void *m = mmap(nullptr, size, PROT_READ, MAP_PRIVATE, fd, 0);
  close(fd);
  if (m == MAP_FAILED) {
    impl_->status = Status::error(weights_path + ": cannot map the weights file");
    return;
  }
  impl_->map = m;
  impl_->mapBytes = size;
  if (!impl_->checkWeights(static_cast<const char *>(m), size)) {
    impl_->status.message = weights_path + ": " + impl_->status.message;
    return;
  }
  impl_->allocateArena();
}

Model::Model() : impl_(new Impl) {
)GEN";
  if (in.opts.embedWeights)
    os << "  if (impl_->checkWeights(reinterpret_cast<const char *>(" << n
       << "_embedded_weights), kWeightsFileBytes)) impl_->allocateArena();\n";
  else
    os << "  impl_->status = Status::error(\"this library has no embedded weights (compile with "
          "--embed-weights); "
          "construct the model from weights.bin\");\n";
  os << R"GEN(}

Model::~Model() {
  if (impl_->map) munmap(impl_->map, impl_->mapBytes);
  std::free(impl_->arena);
  delete impl_;
}

const Status &Model::status() const { return impl_->status; }

const TensorInfo kNoTensor = {"", DType::f32, -1, ""};
const TensorInfo &Model::input_info(int i) { return i >= 0 && i < kNumInputs ? kInputs[i] : kNoTensor; }
const TensorInfo &Model::output_info(int i) { return i >= 0 && i < kNumOutputs ? kOutputs[i] : kNoTensor; }
size_t Model::output_max_bytes(int j) { return j >= 0 && j < kNumOutputs ? kOutputMaxBytes[j] : 0; }
int Model::input_index(const char *name) {
  for (int i = 0; i < kNumInputs; ++i)
    if (std::strcmp(kInputs[i].name, name) == 0) return i;
  return -1;
}
int Model::output_index(const char *name) {
  for (int i = 0; i < kNumOutputs; ++i)
    if (std::strcmp(kOutputs[i].name, name) == 0) return i;
  return -1;
}
)GEN";
  os << "int Model::num_dynamic_dims() { return " << p.symbols.size() << "; }\n"
     << "const char *Model::dynamic_dim_name(int i) { return kDimNames[i]; }\n"
     << "int64_t Model::dynamic_dim_max(int i) { return kDimMax[i]; }\n"
     << "int64_t Model::dynamic_dim_min(int i) { return kDimMin[i]; }\n"
     << "void Model::set_num_threads(int n) {\n"
     << "  halide_set_num_threads(n);\n"
     << "  etac::rt::scratchThreads(n > 0 ? n : etac::rt::defaultKernelThreads());\n"
     << "}\n\n"
     << (in.opts.profile ? profileMethods()
                         : "std::string Model::profile_report(int) const { return \"\"; }\n"
                           "void Model::reset_profile() {}\n")
     << "\n"
     << "Status Model::run(const Inputs &in, Outputs &out) {\n"
     << "  if (!impl_->status) return impl_->status;\n";
  RunWriter(in, os).write();
  os << "}\n\n}  // namespace " << n << "\n\n";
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
     << "  halide_set_num_threads(n);\n"
     << "  etac::rt::scratchThreads(n > 0 ? n : etac::rt::defaultKernelThreads());\n"
     << "}\n"
     << "}\n";
  return os.str();
}

std::string runner(const EmitInput &in) {
  std::string n = in.opts.name;
  std::string text = R"GEN(// NAME_run: runs the generated model on .npy inputs.
//   NAME_run --input NAME=FILE.npy ... --output-dir DIR [--repeat N] [--threads K] [--weights FILE] [--profile-top N]
// writes DIR/<output name>.npy and prints `median_ms: <value>` over the runs;
// a library compiled with --profile then prints its profile (the N top
// kernels and steps, --profile-top N, default 10).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "NAME.h"
#include "etac/runtime/Npy.h"

namespace {

struct Descr {
  const char *npy;
  NAME::DType dtype;
};
const Descr kDescrs[] = {
    {"<f4", NAME::DType::f32}, {"<f8", NAME::DType::f64}, {"<f2", NAME::DType::f16}, {"|i1", NAME::DType::i8},
    {"<i2", NAME::DType::i16}, {"<i4", NAME::DType::i32}, {"<i8", NAME::DType::i64}, {"|u1", NAME::DType::u8},
    {"<u2", NAME::DType::u16}, {"<u4", NAME::DType::u32}, {"<u8", NAME::DType::u64}, {"|b1", NAME::DType::boolean},
};

int die(const std::string &msg) {
  std::fprintf(stderr, "NAME_run: error: %s\n", msg.c_str());
  return 1;
}

}  // namespace

int main(int argc, char **argv) {
  std::vector<etac::rt::NpyArray> arrays(NAME::kNumInputs);
  std::vector<bool> given(NAME::kNumInputs, false);
  std::string outDir, weights = NAME_WEIGHTS_FILE;
  int repeat = 1, threads = 0, profileTop = 10;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    auto value = [&]() -> std::string { return i + 1 < argc ? argv[++i] : ""; };
    if (a == "--input") {
      std::string spec = value();
      size_t eq = spec.find('=');
      if (eq == std::string::npos) return die("--input '" + spec + "' must have the form NAME=FILE.npy");
      int k = NAME::Model::input_index(spec.substr(0, eq).c_str());
      if (k < 0) return die("the model has no input '" + spec.substr(0, eq) + "'");
      std::string err = etac::rt::readNpy(spec.substr(eq + 1), arrays[k]);
      if (!err.empty()) return die(err);
      given[k] = true;
    } else if (a == "--output-dir") {
      outDir = value();
    } else if (a == "--repeat") {
      repeat = std::max(1, std::atoi(value().c_str()));
    } else if (a == "--threads") {
      threads = std::atoi(value().c_str());
    } else if (a == "--weights") {
      weights = value();
    } else if (a == "--profile-top") {
      profileTop = std::max(1, std::atoi(value().c_str()));
    } else {
      return die("unknown argument '" + a + "' (usage: NAME_run --input NAME=FILE.npy ... --output-dir DIR "
                 "[--repeat N] [--threads K] [--weights FILE] [--profile-top N])");
    }
  }
  NAME::Inputs in;
  for (int k = 0; k < NAME::kNumInputs; ++k) {
    const NAME::TensorInfo &info = NAME::Model::input_info(k);
    if (!given[k]) return die(std::string("input '") + info.name + "' " + info.shape + " is not given");
    const etac::rt::NpyArray &a = arrays[k];
    const Descr *d = nullptr;
    for (const Descr &x : kDescrs)
      if (a.descr == x.npy) d = &x;
    if (!d) return die(std::string("input '") + info.name + "': unsupported dtype " + a.descr);
    if (a.shape.size() > 8) return die(std::string("input '") + info.name + "': rank above 8");
    in.t[k].data = a.data.data();
    in.t[k].dtype = d->dtype;
    in.t[k].rank = int(a.shape.size());
    in.t[k].bytes = a.data.size();
    for (size_t i = 0; i < a.shape.size(); ++i) in.t[k].shape[i] = a.shape[i];
  }
  EMBEDDED_OR_FILE
  if (!m.status()) return die(m.status().message);
  if (threads > 0) m.set_num_threads(threads);
  NAME::Outputs out;
  std::vector<double> ms;
  for (int r = 0; r < repeat; ++r) {
    auto t0 = std::chrono::steady_clock::now();
    NAME::Status s = m.run(in, out);
    auto t1 = std::chrono::steady_clock::now();
    if (!s) return die(s.message);
    ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    // --profile: the first run (page faults, cold caches) is left out when there are more.
    if (r == 0 && repeat > 1) m.reset_profile();
  }
  if (!outDir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(outDir, ec);
    if (ec) return die(outDir + ": cannot create the folder");
    for (int j = 0; j < NAME::kNumOutputs; ++j) {
      const NAME::Tensor &t = out.t[j];
      etac::rt::NpyArray a;
      for (const Descr &x : kDescrs)
        if (x.dtype == t.dtype) a.descr = x.npy;
      size_t n = etac::rt::npyElementSize(a.descr);
      for (int i = 0; i < t.rank; ++i) {
        a.shape.push_back(t.shape[i]);
        n *= size_t(t.shape[i]);
      }
      const unsigned char *p = static_cast<const unsigned char *>(t.data);
      a.data.assign(p, p + n);
      std::string path = outDir + "/" + NAME::Model::output_info(j).name + ".npy";
      std::string err = etac::rt::writeNpy(path, a);
      if (!err.empty()) return die(err);
    }
  }
  std::sort(ms.begin(), ms.end());
  std::printf("median_ms: %.3f\n", ms[ms.size() / 2]);
  if (NAME::Model::kProfiled) std::printf("%s", m.profile_report(profileTop).c_str());
  return 0;
}
)GEN";
  std::string ctor = in.opts.embedWeights ? "NAME::Model m;  // embedded weights\n  (void)weights;"
                                          : "NAME::Model m(weights);";
  text.replace(text.find("EMBEDDED_OR_FILE"), std::strlen("EMBEDDED_OR_FILE"), ctor);
  std::string upper = n;
  for (char &c : upper) c = char(std::toupper(static_cast<unsigned char>(c)));
  for (size_t at; (at = text.find("NAME_WEIGHTS_FILE")) != std::string::npos;)
    text.replace(at, std::strlen("NAME_WEIGHTS_FILE"), upper + "_WEIGHTS_FILE");
  for (size_t at; (at = text.find("NAME")) != std::string::npos;) text.replace(at, 4, n);
  return text;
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
  file.assign(rt::kWeightsHeaderBytes + alignUp(p.weightBytes), 0);
  for (const Buffer &b : p.buffers)
    if (b.storage == Storage::Weight) {
      const Tensor *t = constantOf(b.value);
      Tensor packed = b.pack ? b.pack(*t) : Tensor();
      if (b.pack) t = &packed;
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
  writeFile(dir + "/src/" + n + "_run.cpp", runner(in));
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
