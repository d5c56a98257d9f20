#include "etac/frontend/OnnxImporter.h"

#include <onnx/defs/schema.h>
#include <onnx/onnx_pb.h>
#include <onnx/version_converter/convert.h>

#include <fstream>
#include <limits>
#include <set>
#include <sstream>

#include "Einsum.h"
#include "ExternalData.h"
#include "etac/ir/Error.h"
#include "etac/ir/OpRegistry.h"
#include "etac/ir/Verifier.h"

namespace etac {

namespace {

using onnx_import::ExternalDataResolver;
using onnx_import::MappedFile;

std::optional<DType> dtypeFromOnnx(int32_t t) {
  using TP = ::onnx::TensorProto;
  switch (t) {
    case TP::FLOAT:
      return DType::F32;
    case TP::DOUBLE:
      return DType::F64;
    case TP::FLOAT16:
      return DType::F16;
    case TP::BFLOAT16:
      return DType::BF16;
    case TP::INT8:
      return DType::I8;
    case TP::INT16:
      return DType::I16;
    case TP::INT32:
      return DType::I32;
    case TP::INT64:
      return DType::I64;
    case TP::UINT8:
      return DType::U8;
    case TP::UINT16:
      return DType::U16;
    case TP::UINT32:
      return DType::U32;
    case TP::UINT64:
      return DType::U64;
    case TP::BOOL:
      return DType::Bool;
    default:
      return std::nullopt;
  }
}

const char *onnxTypeName(int32_t t) {
  const auto *d = ::onnx::TensorProto::DataType_descriptor()->FindValueByNumber(t);
  return d ? d->name().c_str() : "INVALID";
}

// Internal value names: ONNX names from torch look like
// "/llm/layers.0/Add_output_0"; keep them recognisable but bare.
std::string sanitizeName(const std::string &n) {
  std::string r;
  for (char c : n) {
    bool ok = isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.';
    char out = ok ? c : '.';
    if (out == '.' && (r.empty() || r.back() == '.')) continue;
    r += out;
  }
  while (!r.empty() && r.back() == '.') r.pop_back();
  return r.empty() ? "v" : r;
}

std::string sanitizeSymbol(const std::string &n) {
  std::string r;
  for (char c : n) r += isalnum(static_cast<unsigned char>(c)) ? c : '_';
  if (r.empty() || isdigit(static_cast<unsigned char>(r[0]))) r = "_" + r;
  return r;
}

// A bool is one byte in ONNX's raw data, any non-zero byte meaning true; in
// memory a bool must be 0 or 1 (reading another byte as bool is undefined:
// found by fuzzing), so raw bools are normalised as they are read. External
// bools are therefore copied, not mapped.
void normalizeBools(Tensor &t) {
  auto *bytes = static_cast<unsigned char *>(t.raw());
  for (size_t i = 0; i < t.nbytes(); ++i) bytes[i] = bytes[i] != 0;
}

Tensor loadExternal(const ::onnx::TensorProto &tp, DType dt, const std::vector<int64_t> &shape, size_t nbytes,
                    const std::string &what, ExternalDataResolver &ext) {
  auto bad = [&](const std::string &msg) { fail(what, ": ", msg); };
  std::string location;
  int64_t offset = 0, length = -1;
  for (const auto &kv : tp.external_data()) {
    auto parseNum = [&](const std::string &s) {
      char *end = nullptr;
      errno = 0;
      long long v = std::strtoll(s.c_str(), &end, 10);
      if (s.empty() || *end || errno == ERANGE || v < 0)
        bad("external data " + kv.key() + " '" + s + "' is not a valid non-negative integer");
      return static_cast<int64_t>(v);
    };
    if (kv.key() == "location")
      location = kv.value();
    else if (kv.key() == "offset")
      offset = parseNum(kv.value());
    else if (kv.key() == "length")
      length = parseNum(kv.value());
  }
  if (location.empty()) bad("external data has no location");
  if (length >= 0 && static_cast<size_t>(length) != nbytes)
    bad("external data length " + std::to_string(length) + " does not match its shape (" +
        std::to_string(nbytes) + " bytes)");
  std::shared_ptr<MappedFile> file = ext.open(location, what);
  size_t end = 0;
  if (__builtin_add_overflow(static_cast<size_t>(offset), nbytes, &end) || end > file->size)
    bad("external data [" + std::to_string(offset) + ", +" + std::to_string(nbytes) +
        ") lies beyond the end of '" + location + "' (" + std::to_string(file->size) + " bytes)");
  // Kernels read elements through typed pointers; data at an offset that is
  // not a multiple of the element size is copied rather than mapped.
  if (offset % static_cast<int64_t>(dtypeSize(dt)) != 0 || dt == DType::Bool) {
    Tensor t(dt, shape);
    std::memcpy(t.raw(), file->data + offset, nbytes);
    if (dt == DType::Bool) normalizeBools(t);
    return t;
  }
  return Tensor(dt, shape, file, file->data + offset);
}

// Converts a TensorProto; `what` prefixes error messages. External data is
// resolved through `ext`; with no resolver, external tensors become
// placeholders of the right type (nothing is read).
Tensor tensorFromProto(const ::onnx::TensorProto &tp, const std::string &what, ExternalDataResolver *ext) {
  auto bad = [&](const std::string &msg) { fail(what, ": ", msg); };
  auto dt = dtypeFromOnnx(tp.data_type());
  if (!dt) bad(std::string("unsupported element type ") + onnxTypeName(tp.data_type()));
  if (tp.has_segment()) bad("segmented tensors are not supported");
  std::vector<int64_t> shape(tp.dims().begin(), tp.dims().end());
  for (int64_t d : shape)
    if (d < 0) bad("negative dim " + std::to_string(d));
  int64_t numel = 0;
  try {
    numel = checkedNumel(shape);
  } catch (const Error &) {
    bad("element count overflows");
  }
  size_t nbytes = 0;
  if (__builtin_mul_overflow(static_cast<size_t>(numel), dtypeSize(*dt), &nbytes) ||
      nbytes > (size_t(1) << 40))
    bad("byte size is beyond what can be stored");

  if (tp.data_location() == ::onnx::TensorProto::EXTERNAL) {
    if (!ext) return Tensor::placeholder(*dt, shape);
    return loadExternal(tp, *dt, shape, nbytes, what, *ext);
  }
  // The data must be checked against the shape before the tensor is
  // allocated: a hostile shape claims terabytes that the file does not hold.
  if (tp.has_raw_data()) {
    if (tp.raw_data().size() != nbytes)
      bad("raw data has " + std::to_string(tp.raw_data().size()) + " bytes, its shape needs " +
          std::to_string(nbytes));
    Tensor t(*dt, shape);
    std::memcpy(t.raw(), tp.raw_data().data(), nbytes);
    if (*dt == DType::Bool) normalizeBools(t);
    return t;
  }
  auto need = [&](int64_t have) {
    if (have != numel)
      bad("has " + std::to_string(have) + " values, its shape needs " + std::to_string(numel));
  };
  switch (*dt) {
    case DType::F32:
      need(tp.float_data_size());
      break;
    case DType::F64:
      need(tp.double_data_size());
      break;
    case DType::I64:
      need(tp.int64_data_size());
      break;
    case DType::U32:
    case DType::U64:
      need(tp.uint64_data_size());
      break;
    default:
      need(tp.int32_data_size());
      break;
  }
  Tensor t(*dt, shape);
  if (numel == 0) return t;  // empty repeated fields may have a null data(): no memcpy from it
  switch (*dt) {
    case DType::F32:
      std::memcpy(t.raw(), tp.float_data().data(), nbytes);
      break;
    case DType::F64:
      std::memcpy(t.raw(), tp.double_data().data(), nbytes);
      break;
    case DType::I64:
      std::memcpy(t.raw(), tp.int64_data().data(), nbytes);
      break;
    case DType::U32:
    case DType::U64:
      for (int64_t i = 0; i < numel; ++i) {
        if (*dt == DType::U32)
          t.data<uint32_t>()[i] = static_cast<uint32_t>(tp.uint64_data(i));
        else
          t.data<uint64_t>()[i] = tp.uint64_data(i);
      }
      break;
    case DType::F16:
    case DType::BF16:
      // Stored as their bit patterns in int32_data.
      for (int64_t i = 0; i < numel; ++i) t.data<uint16_t>()[i] = static_cast<uint16_t>(tp.int32_data(i));
      break;
    default:  // i8, i16, i32, u8, u16, bool: int32_data
      for (int64_t i = 0; i < numel; ++i) t.setDouble(i, tp.int32_data(i));
      if (*dt == DType::I32) std::memcpy(t.raw(), tp.int32_data().data(), nbytes);
      break;
  }
  return t;
}

class Importer {
 public:
  Importer(std::string path, const ImportOptions &opts) : path_(std::move(path)), opts_(opts), ext_(path_) {}

  std::unique_ptr<Graph> run() {
    readModel();
    checkSupported(model_.graph());  // first: a model of another domain says so, not "no opset"
    checkOpset();
    g_ = std::make_unique<Graph>();
    const auto &graph = model_.graph();
    g_->name = graph.name().empty() ? "main" : graph.name();
    for (const auto &p : model_.metadata_props()) g_->metadata[p.key()] = p.value();

    std::set<std::string> outputNames;
    for (const auto &o : graph.output()) outputNames.insert(o.name());

    for (const auto &init : graph.initializer()) {
      if (values_.count(init.name())) fail(path_, ": initializer '", init.name(), "' is defined twice");
      Tensor t = loadTensor(init, "initializer '" + init.name() + "'");
      Op *op = g_->addOp("Constant", {}, {{"value", t}}, {{valueName(init.name(), outputNames), t.type()}});
      values_[init.name()] = op->output();
    }
    for (const auto &in : graph.input()) {
      if (values_.count(in.name())) {
        if (!in.type().has_tensor_type() || !dtypeFromOnnx(in.type().tensor_type().elem_type())) continue;
        // An initializer listed as an input too (IR < 4, or a default the
        // caller may override): etac takes the initializer, so the two must
        // agree, or the input names a different tensor that happens to clash.
        TensorType declared = typeOf(in, "graph input '" + in.name() + "'");
        const TensorType &init = values_[in.name()]->type;
        if (!typesCompatible(declared, init))
          fail(path_, ": graph input '", in.name(), "' is declared ", declared.str(),
               " but an initializer of the same name is ", init.str());
        continue;
      }
      if (g_->findValue(in.name())) fail(path_, ": graph input '", in.name(), "' is defined twice");
      TensorType t = typeOf(in, "graph input '" + in.name() + "'");
      if (auto why = sizeOverflow(t)) fail(path_, ": graph input '", in.name(), "' (", t.str(), "): ", *why);
      values_[in.name()] = g_->addInput(in.name(), t);
    }
    std::set<std::string> defined;
    for (const auto &[name, v] : values_) defined.insert(name);
    for (const ::onnx::NodeProto *node : sortedNodes(graph, defined)) importNode(*node, outputNames);

    for (const auto &o : graph.output()) {
      auto it = values_.find(o.name());
      if (it == values_.end()) fail(path_, ": graph output '", o.name(), "' is not produced by any node");
      refineOutputType(*it->second, o);
      g_->outputs.push_back(it->second);
    }
    if (g_->outputs.empty()) fail(path_, ": the graph has no outputs");
    verifyOrThrow(*g_);
    return std::move(g_);
  }

 private:
  std::string path_;
  ImportOptions opts_;
  ExternalDataResolver ext_;
  ::onnx::ModelProto model_;
  std::unique_ptr<Graph> g_;
  std::map<std::string, Value *> values_;  // ONNX name -> value

  [[noreturn]] void failNode(const ::onnx::NodeProto &n, const std::string &msg) const {
    fail(path_, ": node '", n.name(), "' (", n.op_type(), "): ", msg);
  }

  void readModel() {
    std::ifstream f(path_, std::ios::binary | std::ios::ate);
    if (!f) fail(path_, ": cannot open file");
    std::string bytes(static_cast<size_t>(f.tellg()), '\0');
    f.seekg(0);
    if (!f.read(bytes.data(), static_cast<std::streamsize>(bytes.size()))) fail(path_, ": cannot read file");
    if (bytes.empty()) fail(path_, ": file is empty");
    if (!model_.ParseFromString(bytes))
      fail(path_, ": not a valid ONNX model (protobuf parse failed: truncated or corrupted file?)");
    if (!model_.has_graph()) fail(path_, ": the model has no graph (truncated or not an ONNX model?)");
  }

  void checkOpset() {
    int64_t opset = -1;  // int64 as in the file: a narrowing cast would let 2^32+17 pass as 17
    for (const auto &imp : model_.opset_import())
      if (imp.domain().empty() || imp.domain() == "ai.onnx") opset = imp.version();
    if (opset < 0) fail(path_, ": the model imports no opset of the default ONNX domain");
    if (opset > kMaxOpset)
      fail(path_, ": opset ", opset, " is newer than supported (etac supports opsets ", kMinOpset, "-",
           kMaxOpset, ")");
    if (opset >= kMinOpset) return;
    // ONNX's converter assumes a well-formed graph and crashes on a dangling
    // input or an output nothing produces (found by fuzzing): check those
    // first, with the messages a current-opset model would get.
    checkStructure();
    checkSchemas(model_.graph(), opset);
    if (opset < 7) checkGemmShapes(model_.graph(), opset);
    try {
      model_ = ::onnx::version_conversion::ConvertVersion(model_, kMinOpset);
    } catch (const std::exception &e) {
      fail(path_, ": opset ", opset, " is older than supported (", kMinOpset, "-", kMaxOpset,
           ") and ONNX's version converter could not upgrade it: ", e.what());
    }
  }

  // Every node against ONNX's own schema of the model's opset: arity
  // (optional inputs counted as present when named), required inputs and
  // attributes, attribute kinds. ONNX's version converter trusts all of this
  // (an opset-1 Softmax with no input crashed it), so nothing of it runs on a
  // model before this has passed. Subgraphs (If branches) are checked too.
  void checkSchemas(const ::onnx::GraphProto &g, int64_t opset) {
    using AP = ::onnx::AttributeProto;
    const std::string in = " in opset " + std::to_string(opset);
    for (const auto &n : g.node()) {
      if (!(n.domain().empty() || n.domain() == "ai.onnx")) continue;  // checkSupported refused these
      const ::onnx::OpSchema *s =
          ::onnx::OpSchemaRegistry::Schema(n.op_type(), static_cast<int>(opset), ::onnx::ONNX_DOMAIN);
      if (!s || s->Deprecated()) failNode(n, "is not an op" + in);
      auto count = [&](const char *what, int have, int lo, int hi) {
        if (have >= lo && have <= hi) return;
        std::string range = hi == std::numeric_limits<int>::max() ? "at least " + std::to_string(lo)
                            : lo == hi                            ? std::to_string(lo)
                                       : std::to_string(lo) + " to " + std::to_string(hi);
        std::string noun = std::string(what) + (hi == 1 ? "" : "s");
        failNode(n, "expects " + range + " " + noun + in + ", got " + std::to_string(have));
      };
      count("input", n.input_size(), s->min_input(), s->max_input());
      count("output", n.output_size(), s->min_output(), s->max_output());
      const auto &formals = s->inputs();
      for (int i = 0; i < n.input_size() && !formals.empty(); ++i) {
        const auto &f = formals[std::min<size_t>(i, formals.size() - 1)];
        if (n.input(i).empty() && f.GetOption() != ::onnx::OpSchema::Optional)
          failNode(n, "input " + std::to_string(i) + " ('" + f.GetName() + "') is required" + in);
      }
      std::set<std::string> given;
      for (const auto &a : n.attribute()) {
        if (!given.insert(a.name()).second) failNode(n, "attribute '" + a.name() + "' is given twice");
        auto it = s->attributes().find(a.name());
        if (it == s->attributes().end()) failNode(n, "attribute '" + a.name() + "' is not defined" + in);
        if (static_cast<int>(a.type()) != static_cast<int>(it->second.type))
          failNode(n, "attribute '" + a.name() + "' must be " +
                          AP::AttributeType_Name(static_cast<AP::AttributeType>(it->second.type)) + in +
                          ", got " + AP::AttributeType_Name(a.type()));
        if (a.type() == AP::GRAPH) checkSchemas(a.g(), opset);
        for (const auto &sub : a.graphs()) checkSchemas(sub, opset);
      }
      for (const auto &[name, attr] : s->attributes())
        if (attr.required && !given.count(name))
          failNode(n, "missing required attribute '" + name + "'" + in);
    }
  }

  // Names are defined once, every input is defined, no cycles, every graph
  // output is defined: what import checks as it goes, up front.
  // ONNX's Gemm 6 -> 7 adapter indexes the shapes of A and B as matrices and
  // reads C's (found by fuzzing: an unknown or rank-1 shape crashed it), so
  // before it runs each of them must have a recorded shape, A and B rank 2.
  void checkGemmShapes(const ::onnx::GraphProto &g, int64_t opset) {
    std::map<std::string, int> rank;  // values whose type records a shape
    auto note = [&](const ::onnx::ValueInfoProto &v) {
      if (v.type().has_tensor_type() && v.type().tensor_type().has_shape())
        rank[v.name()] = v.type().tensor_type().shape().dim_size();
    };
    for (const auto &v : g.input()) note(v);
    for (const auto &v : g.value_info()) note(v);
    for (const auto &v : g.output()) note(v);
    for (const auto &t : g.initializer()) rank[t.name()] = t.dims_size();
    for (const auto &n : g.node()) {
      if (n.op_type() != "Gemm" || !(n.domain().empty() || n.domain() == "ai.onnx")) continue;
      for (int i = 0; i < n.input_size() && i < 3; ++i) {
        const std::string &v = n.input(i);
        auto it = rank.find(v);
        std::string what = it == rank.end() ? std::string("has no recorded shape")
                                            : "has rank " + std::to_string(it->second);
        if (it != rank.end() && (i == 2 || it->second == 2)) continue;
        failNode(n, "in opset " + std::to_string(opset) + " needs ONNX's version converter, which needs " +
                        (i == 2 ? std::string("the shape of C") : std::string("A and B as matrices")) +
                        ", but input '" + v + "' " + what +
                        " (give its shape in value_info, or export at opset 7 or later)");
      }
    }
  }

  void checkStructure() {
    const auto &graph = model_.graph();
    std::set<std::string> defined;
    for (const auto &init : graph.initializer())
      if (!defined.insert(init.name()).second)
        fail(path_, ": initializer '", init.name(), "' is defined twice");
    for (const auto &in : graph.input()) defined.insert(in.name());
    sortedNodes(graph, defined);
    for (const auto &n : graph.node())
      for (const auto &o : n.output()) defined.insert(o);
    for (const auto &o : graph.output())
      if (!defined.count(o.name()))
        fail(path_, ": graph output '", o.name(), "' is not produced by any node");
  }

  // One error listing every unsupported op type, with a node that uses it.
  // If and Einsum are not IR ops: the importer resolves or lowers them.
  void checkSupported(const ::onnx::GraphProto &graph) {
    std::map<std::string, std::string> unsupported;
    for (const auto &n : graph.node()) {
      bool defaultDomain = n.domain().empty() || n.domain() == "ai.onnx";
      if (defaultDomain &&
          (OpRegistry::get().find(n.op_type()) || n.op_type() == "If" || n.op_type() == "Einsum"))
        continue;
      std::string key = defaultDomain ? n.op_type() : n.domain() + "." + n.op_type();
      if (!unsupported.count(key)) unsupported[key] = n.name().empty() ? "<unnamed>" : n.name();
    }
    if (unsupported.empty()) return;
    std::ostringstream os;
    os << path_ << ": unsupported op" << (unsupported.size() > 1 ? "s" : "") << ": ";
    bool first = true;
    for (const auto &[op, node] : unsupported) {
      os << (first ? "" : ", ") << op << " (node '" << node << "')";
      first = false;
    }
    throw Error(os.str());
  }

  std::string valueName(const std::string &onnxName, const std::set<std::string> &outputNames) {
    return outputNames.count(onnxName) ? onnxName : sanitizeName(onnxName);
  }

  TensorType typeOf(const ::onnx::ValueInfoProto &vi, const std::string &what) {
    if (!vi.type().has_tensor_type()) fail(path_, ": ", what, " is not a tensor");
    const auto &tt = vi.type().tensor_type();
    auto dt = dtypeFromOnnx(tt.elem_type());
    if (!dt) fail(path_, ": ", what, " has unsupported element type ", onnxTypeName(tt.elem_type()));
    if (!tt.has_shape()) return TensorType::unranked(*dt);
    std::vector<Dim> dims;
    for (const auto &d : tt.shape().dim()) {
      if (d.has_dim_value()) {
        if (d.dim_value() < 0) fail(path_, ": ", what, " has negative dim ", d.dim_value());
        dims.push_back(Dim(d.dim_value()));
      } else if (d.has_dim_param() && !d.dim_param().empty()) {
        dims.push_back(Dim::symbol(sanitizeSymbol(d.dim_param())));
      } else {
        dims.push_back(Dim::unknown());
      }
    }
    return TensorType(*dt, dims);
  }

  // Why a value of type `t` cannot exist, if it cannot: its element count
  // or byte size does not fit in 64 bits. Symbolic dims are at least 1
  // (OpRegistry.h), so the product of the constant dims is a lower bound
  // and its overflow already decides. Offsets and sizes downstream (the
  // planner's arena, the kernels' loops) are 64-bit: such a value would wrap.
  static std::optional<std::string> sizeOverflow(const TensorType &t) {
    if (!t.ranked) return std::nullopt;
    int64_t n = 1;
    for (const Dim &d : t.dims)
      if (d.isConstant() && __builtin_mul_overflow(n, d.value(), &n))
        return std::string("its element count overflows 64 bits");
    uint64_t bytes = 0;
    if (__builtin_mul_overflow(static_cast<uint64_t>(n), static_cast<uint64_t>(dtypeSize(t.dtype)), &bytes) ||
        bytes > static_cast<uint64_t>(std::numeric_limits<int64_t>::max()))
      return std::string("its byte size overflows 64 bits");
    return std::nullopt;
  }

  Tensor loadTensor(const ::onnx::TensorProto &tp, const std::string &what) {
    return tensorFromProto(tp, path_ + ": " + what, opts_.loadExternalData ? &ext_ : nullptr);
  }

  // The nodes in a topological order. ONNX requires the file to be sorted
  // already; sorting here turns a cycle or a dangling input into a clear error.
  // The outer-scope names that the subgraphs of `n` (If branches) use: inputs
  // of `n` as much as its listed ones, for ordering and for dangling checks.
  static void outerNames(const ::onnx::GraphProto &g, std::set<std::string> &local,
                         std::set<std::string> &out) {
    for (const auto &i : g.initializer()) local.insert(i.name());
    for (const auto &i : g.input()) local.insert(i.name());
    for (const auto &n : g.node()) {
      for (const auto &i : n.input())
        if (!i.empty() && !local.count(i)) out.insert(i);
      for (const auto &a : n.attribute()) {
        if (a.has_g()) {
          std::set<std::string> inner = local;
          outerNames(a.g(), inner, out);
        }
        for (const auto &sub : a.graphs()) {
          std::set<std::string> inner = local;
          outerNames(sub, inner, out);
        }
      }
      for (const auto &o : n.output()) local.insert(o);
    }
    for (const auto &o : g.output())
      if (!local.count(o.name())) out.insert(o.name());
  }

  static std::vector<std::string> nodeInputs(const ::onnx::NodeProto &n) {
    std::vector<std::string> r(n.input().begin(), n.input().end());
    std::set<std::string> outer;
    for (const auto &a : n.attribute()) {
      std::set<std::string> local;
      if (a.has_g()) outerNames(a.g(), local, outer);
      for (const auto &sub : a.graphs()) {
        local.clear();
        outerNames(sub, local, outer);
      }
    }
    r.insert(r.end(), outer.begin(), outer.end());
    return r;
  }

  std::vector<const ::onnx::NodeProto *> sortedNodes(const ::onnx::GraphProto &graph,
                                                     const std::set<std::string> &defined) {
    const auto &nodes = graph.node();
    std::vector<std::vector<std::string>> inputs;
    for (const auto &n : nodes) inputs.push_back(nodeInputs(n));
    std::map<std::string, int> producer;
    for (int i = 0; i < nodes.size(); ++i)
      for (const auto &o : nodes[i].output()) {
        if (o.empty()) continue;
        if (defined.count(o) || producer.count(o))
          failNode(nodes[i], "output '" + o + "' is already defined " +
                                 (defined.count(o) ? std::string("as a graph input or initializer")
                                                   : "by node '" + nodes[producer[o]].name() + "'"));
        producer[o] = i;
      }
    std::vector<int> state(nodes.size(), 0);  // 0 new, 1 on stack, 2 done
    std::vector<const ::onnx::NodeProto *> order;
    // Iterative DFS: the graphs are deep (thousands of chained nodes).
    for (int root = 0; root < nodes.size(); ++root) {
      if (state[root]) continue;
      std::vector<std::pair<int, int>> stack{{root, 0}};
      state[root] = 1;
      while (!stack.empty()) {
        auto &[n, next] = stack.back();
        const auto &node = nodes[n];
        if (next < static_cast<int>(inputs[n].size())) {
          const std::string &in = inputs[n][next++];
          if (in.empty() || defined.count(in)) continue;
          auto it = producer.find(in);
          if (it == producer.end())
            failNode(node, "input '" + in + "' is not produced by any node, initializer or graph input");
          if (state[it->second] == 1) failNode(node, "the graph has a cycle through input '" + in + "'");
          if (state[it->second] == 0) {
            state[it->second] = 1;
            stack.push_back({it->second, 0});
          }
          continue;
        }
        state[n] = 2;
        order.push_back(&node);
        stack.pop_back();
      }
    }
    return order;
  }

  Attribute convertAttr(const ::onnx::NodeProto &n, const ::onnx::AttributeProto &a) {
    using AP = ::onnx::AttributeProto;
    if (!a.ref_attr_name().empty())
      failNode(n, "attribute '" + a.name() + "' refers to a function attribute");
    auto asDType = [&](int64_t code) {
      auto dt = dtypeFromOnnx(static_cast<int32_t>(code));
      if (!dt)
        failNode(n, "attribute '" + a.name() + "': unsupported element type " +
                        onnxTypeName(static_cast<int32_t>(code)));
      return *dt;
    };
    bool isTypeAttr =
        (n.op_type() == "Cast" && a.name() == "to") || (n.op_type() == "EyeLike" && a.name() == "dtype");
    switch (a.type()) {
      case AP::INT:
        if (isTypeAttr) return asDType(a.i());
        return static_cast<int64_t>(a.i());
      case AP::FLOAT:
        return static_cast<double>(a.f());
      case AP::STRING:
        return a.s();
      case AP::INTS:
        return std::vector<int64_t>(a.ints().begin(), a.ints().end());
      case AP::FLOATS:
        return std::vector<double>(a.floats().begin(), a.floats().end());
      case AP::STRINGS:
        return std::vector<std::string>(a.strings().begin(), a.strings().end());
      case AP::TENSOR:
        return loadTensor(a.t(),
                          "node '" + n.name() + "' (" + n.op_type() + ") attribute '" + a.name() + "'");
      default:
        failNode(n, "attribute '" + a.name() + "' has an unsupported kind (" +
                        AP::AttributeType_Name(a.type()) + ")");
    }
  }

  // Constant's value_* forms all become one `value` tensor attribute.
  Tensor constantValue(const ::onnx::NodeProto &n) {
    if (n.attribute_size() != 1) failNode(n, "needs exactly one value attribute");
    const auto &a = n.attribute(0);
    const std::string &k = a.name();
    if (k == "value") {
      if (a.type() != ::onnx::AttributeProto::TENSOR) failNode(n, "attribute 'value' must be a tensor");
      return loadTensor(a.t(), "node '" + n.name() + "' (Constant) value");
    }
    if (k == "value_float") return Tensor::fromVector<float>(DType::F32, {}, {a.f()});
    if (k == "value_floats")
      return Tensor::fromVector<float>(DType::F32, {a.floats_size()}, {a.floats().begin(), a.floats().end()});
    if (k == "value_int") return Tensor::fromVector<int64_t>(DType::I64, {}, {a.i()});
    if (k == "value_ints")
      return Tensor::fromVector<int64_t>(DType::I64, {a.ints_size()}, {a.ints().begin(), a.ints().end()});
    failNode(n, "attribute '" + k + "' is not supported (string and sparse constants are not)");
  }

  void importNode(const ::onnx::NodeProto &n, const std::set<std::string> &outputNames) {
    if (n.op_type() == "If") return importIf(n, outputNames);
    std::map<std::string, Attribute> attrs;
    if (n.op_type() == "Constant") {
      attrs["value"] = constantValue(n);
    } else {
      for (const auto &a : n.attribute()) {
        if (attrs.count(a.name())) failNode(n, "attribute '" + a.name() + "' is given twice");
        attrs[a.name()] = convertAttr(n, a);
      }
    }
    std::vector<Value *> ins;
    for (const auto &in : n.input()) ins.push_back(in.empty() ? nullptr : values_.at(in));
    while (!ins.empty() && !ins.back()) ins.pop_back();  // trailing absent inputs

    // Absent outputs in the middle still get a (never used) value; trailing
    // ones are dropped so that output counts mean what the op means.
    int numOuts = n.output_size();
    while (numOuts > 0 && n.output(numOuts - 1).empty()) --numOuts;
    if (numOuts == 0) failNode(n, "has no outputs");
    std::vector<std::pair<std::string, TensorType>> outs;
    for (int i = 0; i < numOuts; ++i) {
      const std::string &o = n.output(i);
      outs.push_back(
          {o.empty() ? sanitizeName(n.name()) + ".unused" : valueName(o, outputNames), TensorType()});
    }
    for (int i = 0; i < numOuts; ++i)
      if (values_.count(n.output(i)))
        failNode(n, "output '" + n.output(i) + "' is already defined (in an enclosing or inlined graph)");
    if (n.op_type() == "Einsum") return importEinsum(n, ins, attrs, outs);
    Op *op = addTypedOp(n, n.op_type(), ins, attrs, outs);
    for (int i = 0; i < numOuts; ++i)
      if (!n.output(i).empty()) values_[n.output(i)] = op->outputs[i];
  }

  // The value of an If's condition, if known at import: a constant, or a
  // shape value folded from symbolic shapes (torch exports
  // `x.squeeze(1)` on a dim it cannot prove is 1 as
  // If(Equal(Gather(Shape(x), 1), 1), Squeeze, Identity)).
  static std::optional<bool> foldedCondition(const Value &cond) {
    if (cond.type.dtype != DType::Bool || cond.type.numElements() != std::optional<int64_t>(1))
      return std::nullopt;
    if (cond.producer && cond.producer->kind == "Constant")
      return cond.producer->getTensor("value").getInt(0) != 0;
    if (cond.shapeValue && cond.shapeValue->size() == 1 && (*cond.shapeValue)[0].isConstant())
      return (*cond.shapeValue)[0].value() != 0;
    return std::nullopt;
  }

  // An If whose condition folds is replaced by the taken branch, inlined: its
  // nodes are imported here (outer names resolve through values_, as ONNX's
  // scoping has it), its outputs become the If's. Any other If is refused
  // like an op etac does not have: it would need control flow at run time.
  void importIf(const ::onnx::NodeProto &n, const std::set<std::string> &outputNames) {
    if (n.input_size() != 1 || n.input(0).empty()) failNode(n, "expects 1 input (the condition)");
    const Value &cond = *values_.at(n.input(0));
    std::optional<bool> taken = foldedCondition(cond);
    if (!taken)
      fail(path_, ": unsupported op: If (node '", n.name().empty() ? "<unnamed>" : n.name(),
           "'): its condition ", cond.type.str(),
           " is not known at import (only an If on shapes is resolved)");
    const char *which = *taken ? "then_branch" : "else_branch";
    const ::onnx::GraphProto *branch = nullptr;
    for (const auto &a : n.attribute())
      if (a.name() == which && a.type() == ::onnx::AttributeProto::GRAPH) branch = &a.g();
    if (!branch) failNode(n, std::string("has no graph attribute '") + which + "'");
    if (branch->input_size() != 0) failNode(n, std::string(which) + " must have no inputs");
    if (branch->output_size() != n.output_size())
      failNode(n, std::string(which) + " has " + std::to_string(branch->output_size()) + " outputs for " +
                      std::to_string(n.output_size()) + " of the node");
    checkSupported(*branch);
    for (const auto &init : branch->initializer()) {
      if (values_.count(init.name()))
        failNode(n, std::string(which) + " initializer '" + init.name() + "' is already defined");
      Tensor t = loadTensor(init, "initializer '" + init.name() + "'");
      Op *op = g_->addOp("Constant", {}, {{"value", t}}, {{sanitizeName(init.name()), t.type()}});
      values_[init.name()] = op->output();
    }
    std::set<std::string> defined;
    for (const auto &[name, v] : values_) defined.insert(name);
    for (const ::onnx::NodeProto *node : sortedNodes(*branch, defined)) importNode(*node, outputNames);
    for (int i = 0; i < n.output_size(); ++i) {
      const std::string &o = n.output(i), &from = branch->output(i).name();
      auto it = values_.find(from);
      if (it == values_.end())
        failNode(n, std::string(which) + " output '" + from + "' is not produced by any node");
      if (o.empty()) continue;
      if (values_.count(o)) failNode(n, "output '" + o + "' is already defined");
      Value *v = it->second;
      // A graph output keeps its ONNX name: give it a value of its own.
      if (outputNames.count(o)) v = addTypedOp(n, "Identity", {v}, {}, {{o, TensorType()}})->output();
      values_[o] = v;
    }
  }

  // Adds an op for node `n` and types it; an error names the ONNX node.
  Op *addTypedOp(const ::onnx::NodeProto &n, const std::string &kind, const std::vector<Value *> &ins,
                 const std::map<std::string, Attribute> &attrs,
                 const std::vector<std::pair<std::string, TensorType>> &outs) {
    Op *op = g_->addOp(kind, ins, attrs, outs);
    InferredOp inferred;
    try {
      inferred = inferOp(*op);
    } catch (const Error &e) {
      // The type function's message names the op by its IR value; name the
      // ONNX node instead (and the op, when it is part of the node's lowering).
      std::string msg = e.what();
      std::string prefix = op->describe() + ": ";
      if (msg.rfind(prefix, 0) == 0) msg = msg.substr(prefix.size());
      failNode(n, kind == n.op_type() ? msg : "in its lowering, " + kind + ": " + msg);
    }
    for (size_t i = 0; i < outs.size(); ++i) {
      if (auto why = sizeOverflow(inferred.types[i]))
        failNode(n, "result '" + outs[i].first + "' (" + inferred.types[i].str() + "): " + *why);
      op->outputs[i]->type = inferred.types[i];
      op->outputs[i]->shapeValue = inferred.values[i];
    }
    return op;
  }

  // Einsum becomes existing ops (Einsum.h); the last one's result takes the
  // node's output name.
  void importEinsum(const ::onnx::NodeProto &n, const std::vector<Value *> &ins,
                    const std::map<std::string, Attribute> &attrs,
                    const std::vector<std::pair<std::string, TensorType>> &outs) {
    if (outs.size() != 1) failNode(n, "expects 1 output, got " + std::to_string(outs.size()));
    auto eq = attrs.find("equation");
    if (eq == attrs.end() || !std::holds_alternative<std::string>(eq->second))
      failNode(n, "needs a string attribute 'equation'");
    if (attrs.size() != 1) failNode(n, "has attributes other than 'equation'");
    for (size_t i = 0; i < ins.size(); ++i)
      if (!ins[i]) failNode(n, "input " + std::to_string(i) + " is absent");
    std::string hint = sanitizeName(n.name().empty() ? n.output(0) : n.name()) + ".einsum";
    onnx_import::EmitOp emit = [&](const std::string &kind, std::vector<Value *> in,
                                   std::map<std::string, Attribute> a) {
      return addTypedOp(n, kind, in, a, {{hint, TensorType()}})->output();
    };
    Value *r = nullptr;
    try {
      r = onnx_import::lowerEinsum(std::get<std::string>(eq->second), ins, emit);
    } catch (const Error &e) {
      std::string msg = e.what();
      if (msg.rfind(path_ + ": ", 0) == 0) throw;  // already names the node
      failNode(n, msg);
    }
    if (!g_->rename(r, outs[0].first)) {
      r = addTypedOp(n, "Identity", {r}, {}, outs)->output();
    }
    values_[n.output(0)] = r;
  }

  // The declared output type may know dims our inference left unknown; it
  // must not contradict what we inferred.
  void refineOutputType(Value &v, const ::onnx::ValueInfoProto &vi) {
    if (!vi.has_type() || !vi.type().has_tensor_type()) return;
    const auto &tt = vi.type().tensor_type();
    if (tt.elem_type() == 0) return;
    TensorType declared = typeOf(vi, "graph output '" + vi.name() + "'");
    if (declared.dtype != v.type.dtype)
      fail(path_, ": graph output '", vi.name(), "' is declared ", dtypeName(declared.dtype),
           " but computed as ", dtypeName(v.type.dtype));
    if (!declared.ranked) return;
    if (!v.type.ranked) {
      v.type = declared;
      return;
    }
    if (declared.rank() != v.type.rank())
      fail(path_, ": graph output '", vi.name(), "' is declared ", declared.str(), " but computed as ",
           v.type.str());
    for (size_t i = 0; i < declared.rank(); ++i) {
      Dim &have = v.type.dims[i];
      const Dim &want = declared.dims[i];
      if (have.isUnknown() && want.isConstant())
        have = want;
      else if (have.isConstant() && want.isConstant() && have != want)
        fail(path_, ": graph output '", vi.name(), "' is declared ", declared.str(), " but computed as ",
             v.type.str());
    }
  }
};

}  // namespace

std::unique_ptr<Graph> importOnnx(const std::string &path, const ImportOptions &opts) {
  return Importer(path, opts).run();
}

Tensor readOnnxTensorFile(const std::string &path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) fail(path, ": cannot open file");
  ::onnx::TensorProto tp;
  if (!tp.ParseFromIstream(&f)) fail(path, ": not a valid ONNX TensorProto");
  ExternalDataResolver ext(path);
  return tensorFromProto(tp, path, &ext);
}

}  // namespace etac
