#include "etac/ir/Printer.h"

#include <cmath>
#include <cstdio>
#include <sstream>

#include "etac/ir/Error.h"

namespace etac {

namespace {

// Tensors up to this many elements print as a readable list, larger ones as
// a hex dump of their bytes (exact and compact).
constexpr int64_t kMaxListElements = 64;

bool isBareName(const std::string &s) {
  if (s.empty()) return false;
  for (char ch : s)
    if (!(isalnum(static_cast<unsigned char>(ch)) || ch == '_' || ch == '.')) return false;
  return true;
}

std::string quoted(const std::string &s) {
  std::string r = "\"";
  for (unsigned char ch : s) {
    if (ch == '"' || ch == '\\') {
      r += '\\';
      r += static_cast<char>(ch);
    } else if (ch < 0x20 || ch >= 0x7f) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02x", ch);
      r += buf;
    } else {
      r += static_cast<char>(ch);
    }
  }
  return r + "\"";
}

std::string name(const std::string &s) {
  return isBareName(s) ? s : quoted(s);
}

std::string valueRef(const Value *v) {
  return v ? "%" + name(v->name) : "_";
}

// Shortest text that reads back to the same value of type T (float or
// double), always with a '.', 'e', or a non-finite name so that it never
// parses as an integer.
template <typename T>
std::string formatFloat(T v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v < 0 ? "-inf" : "inf";
  char buf[40];
  for (int p = 1; p <= 17; ++p) {
    std::snprintf(buf, sizeof buf, "%.*g", p, static_cast<double>(v));
    if (static_cast<T>(std::strtod(buf, nullptr)) == v) break;
  }
  std::string s = buf;
  if (s.find_first_of(".e") == std::string::npos) s += ".0";
  return s;
}

std::string formatElement(const Tensor &t, int64_t i) {
  switch (t.dtype()) {
    case DType::F64:
      return formatFloat(t.getDouble(i));
    case DType::F32:
    case DType::F16:
    case DType::BF16:
      return formatFloat(static_cast<float>(t.getDouble(i)));
    case DType::U64:
      return std::to_string(t.data<uint64_t>()[i]);
    default:
      return std::to_string(t.getInt(i));
  }
}

std::string formatTensor(const Tensor &t, const PrintOptions &opts) {
  std::ostringstream os;
  os << "dense<" << t.type().str() << ":";
  if (opts.elideTensorsAbove >= 0 && t.numel() > opts.elideTensorsAbove) {
    os << " ...>";
    return os.str();
  }
  if (t.numel() <= kMaxListElements) {
    for (int64_t i = 0; i < t.numel(); ++i) os << (i ? ", " : " ") << formatElement(t, i);
  } else {
    static const char *hex = "0123456789ABCDEF";
    std::string s = " 0x";
    const auto *p = static_cast<const unsigned char *>(t.raw());
    s.reserve(t.nbytes() * 2 + 4);
    for (size_t i = 0; i < t.nbytes(); ++i) {
      s += hex[p[i] >> 4];
      s += hex[p[i] & 15];
    }
    os << s;
  }
  os << ">";
  return os.str();
}

template <typename T, typename F>
std::string formatList(const std::vector<T> &v, const char *emptyName, F &&fmt) {
  if (v.empty()) return std::string(emptyName) + "[]";
  std::string s = "[";
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + fmt(v[i]);
  return s + "]";
}

}  // namespace

std::string printAttribute(const Attribute &a, const PrintOptions &opts) {
  switch (attrKind(a)) {
    case AttrKind::Int:
      return std::to_string(std::get<int64_t>(a));
    case AttrKind::Float:
      return formatFloat(std::get<double>(a));
    case AttrKind::String:
      return quoted(std::get<std::string>(a));
    case AttrKind::Ints:
      return formatList(std::get<std::vector<int64_t>>(a), "ints",
                        [](int64_t x) { return std::to_string(x); });
    case AttrKind::Floats:
      return formatList(std::get<std::vector<double>>(a), "floats", [](double x) { return formatFloat(x); });
    case AttrKind::Strings:
      return formatList(std::get<std::vector<std::string>>(a), "strings", quoted);
    case AttrKind::Tensor:
      return formatTensor(std::get<Tensor>(a), opts);
    case AttrKind::Type:
      return dtypeName(std::get<DType>(a));
  }
  return "";
}

namespace {

void printRegion(std::ostream &os, const Graph &g, const PrintOptions &opts, const std::string &indent);

// The body of a graph or region: metadata, ops (with their regions, one
// level deeper), the return.
void printOps(std::ostream &os, const Graph &g, const PrintOptions &opts, const std::string &indent) {
  for (const auto &[k, v] : g.metadata) os << indent << "meta " << quoted(k) << " = " << quoted(v) << "\n";
  for (const auto &op : g.ops()) {
    os << indent;
    for (size_t i = 0; i < op->outputs.size(); ++i) os << (i ? ", " : "") << valueRef(op->outputs[i]);
    os << " = " << name(op->kind) << "(";
    for (size_t i = 0; i < op->inputs.size(); ++i) os << (i ? ", " : "") << valueRef(op->inputs[i]);
    os << ")";
    if (!op->attrs.empty()) {
      os << " {";
      bool first = true;
      for (const auto &[k, v] : op->attrs) {
        os << (first ? "" : ", ") << name(k) << " = " << printAttribute(v, opts);
        first = false;
      }
      os << "}";
    }
    os << " :";
    for (size_t i = 0; i < op->outputs.size(); ++i) os << (i ? ", " : " ") << op->outputs[i]->type.str();
    for (const auto &r : op->regions) printRegion(os, *r, opts, indent);
    os << "\n";
  }
  os << indent << "return";
  for (size_t i = 0; i < g.outputs.size(); ++i) os << (i ? ", " : " ") << valueRef(g.outputs[i]);
  os << "\n";
}

// ` {`, `inputs(...)`, the ops, `}`, at one level deeper than the op. A
// region's name is not part of the IR and is not printed.
void printRegion(std::ostream &os, const Graph &g, const PrintOptions &opts, const std::string &indent) {
  std::string inner = indent + "  ";
  os << " {\n" << inner << "inputs(";
  for (size_t i = 0; i < g.inputs.size(); ++i)
    os << (i ? ", " : "") << valueRef(g.inputs[i]) << ": " << g.inputs[i]->type.str();
  os << ")\n";
  printOps(os, g, opts, inner);
  os << indent << "}";
}

}  // namespace

void printGraph(std::ostream &os, const Graph &g, const PrintOptions &opts) {
  os << "graph @" << name(g.name) << "(";
  for (size_t i = 0; i < g.inputs.size(); ++i)
    os << (i ? ", " : "") << valueRef(g.inputs[i]) << ": " << g.inputs[i]->type.str();
  os << ") {\n";
  printOps(os, g, opts, "  ");
  os << "}\n";
}

std::string printGraph(const Graph &g, const PrintOptions &opts) {
  std::ostringstream os;
  printGraph(os, g, opts);
  return os.str();
}

}  // namespace etac
