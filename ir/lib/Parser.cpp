#include "etac/ir/Parser.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

#include "etac/ir/Error.h"

namespace etac {

namespace {

// A recursive-descent parser working directly on the characters; the grammar
// is small enough that a separate lexer would only add code.
class Parser {
 public:
  Parser(const std::string &text, const std::string &file) : s_(text), file_(file) {}

  std::unique_ptr<Graph> parse() {
    auto g = std::make_unique<Graph>();
    expectWord("graph");
    expect('@');
    g->name = parseName();
    parseInputs(*g);
    expect('{');
    parseOps(*g);
    expect('}');
    skipWs();
    if (pos_ != s_.size()) error("unexpected text after the graph");
    return g;
  }

 private:
  const std::string &s_;
  std::string file_;
  size_t pos_ = 0;
  // The graphs enclosing the region being parsed, outermost first: only to
  // say why a body's use of an outer value is an error.
  std::vector<const Graph *> enclosing_;
  static constexpr size_t kMaxRegionDepth = 64;

  // `(%a: T, ...)`
  void parseInputs(Graph &g) {
    expect('(');
    if (accept(')')) return;
    do {
      expect('%');
      std::string n = parseName();
      expect(':');
      TensorType t = parseType();
      if (g.findValue(n)) error("input %" + n + " is defined twice");
      g.addInput(n, t);
    } while (accept(','));
    expect(')');
  }

  // Metadata and ops up to and including the `return`.
  void parseOps(Graph &g) {
    for (;;) {
      skipWs();
      if (peekWord("meta")) {
        expectWord("meta");
        std::string k = parseString();
        expect('=');
        g.metadata[k] = parseString();
      } else if (peekWord("return")) {
        expectWord("return");
        skipWs();
        if (peek() == '%') {
          do g.outputs.push_back(parseUse(g));
          while (accept(','));
        }
        return;
      } else {
        parseOp(g);
      }
    }
  }

  // `{ inputs(...) ops return }` after an op's result types; see Printer.h.
  std::unique_ptr<Graph> parseRegion(const Graph &parent) {
    // Bodies nest by recursion; a bound keeps hostile input from overflowing
    // the stack (the model nests two levels at most).
    if (enclosing_.size() >= kMaxRegionDepth)
      error("regions nested more than " + std::to_string(kMaxRegionDepth) + " deep");
    auto body = std::make_unique<Graph>();
    body->name = "body";
    expectWord("inputs");
    parseInputs(*body);
    enclosing_.push_back(&parent);
    parseOps(*body);
    enclosing_.pop_back();
    expect('}');
    return body;
  }

  [[noreturn]] void error(const std::string &msg) const {
    size_t line = 1, col = 1;
    for (size_t i = 0; i < pos_ && i < s_.size(); ++i) {
      if (s_[i] == '\n') {
        ++line;
        col = 1;
      } else {
        ++col;
      }
    }
    fail(file_, ":", line, ":", col, ": ", msg);
  }

  void skipWs() {
    while (pos_ < s_.size()) {
      if (isspace(static_cast<unsigned char>(s_[pos_]))) {
        ++pos_;
      } else if (s_[pos_] == '/' && pos_ + 1 < s_.size() && s_[pos_ + 1] == '/') {
        while (pos_ < s_.size() && s_[pos_] != '\n') ++pos_;  // // comment
      } else {
        break;
      }
    }
  }
  char peek() {
    skipWs();
    return pos_ < s_.size() ? s_[pos_] : '\0';
  }
  bool accept(char c) {
    if (peek() != c) return false;
    ++pos_;
    return true;
  }
  void expect(char c) {
    if (!accept(c)) error(std::string("expected '") + c + "'");
  }
  static bool isNameChar(char c) { return isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.'; }
  bool peekWord(const char *w) {
    skipWs();
    size_t n = std::strlen(w);
    return s_.compare(pos_, n, w) == 0 && (pos_ + n == s_.size() || !isNameChar(s_[pos_ + n]));
  }
  void expectWord(const char *w) {
    if (!peekWord(w)) error(std::string("expected '") + w + "'");
    pos_ += std::strlen(w);
  }
  std::string parseBare() {
    skipWs();
    size_t start = pos_;
    while (pos_ < s_.size() && isNameChar(s_[pos_])) ++pos_;
    if (start == pos_) error("expected a name");
    return s_.substr(start, pos_ - start);
  }
  std::string parseString() {
    expect('"');
    std::string r;
    for (;;) {
      if (pos_ >= s_.size()) error("unterminated string");
      char c = s_[pos_++];
      if (c == '"') return r;
      if (c != '\\') {
        r += c;
        continue;
      }
      if (pos_ >= s_.size()) error("unterminated string");
      char e = s_[pos_++];
      if (e == 'x') {
        if (pos_ + 2 > s_.size() || !isxdigit(static_cast<unsigned char>(s_[pos_])) ||
            !isxdigit(static_cast<unsigned char>(s_[pos_ + 1])))
          error("bad \\x escape");
        r += static_cast<char>(std::stoi(s_.substr(pos_, 2), nullptr, 16));
        pos_ += 2;
      } else if (e == '"' || e == '\\') {
        r += e;
      } else {
        error(std::string("unknown escape \\") + e);
      }
    }
  }
  // A value, op or graph name: bare or quoted.
  std::string parseName() { return peek() == '"' ? parseString() : parseBare(); }

  int64_t parseInt() {
    skipWs();
    size_t start = pos_;
    if (pos_ < s_.size() && (s_[pos_] == '-' || s_[pos_] == '+')) ++pos_;
    while (pos_ < s_.size() && isdigit(static_cast<unsigned char>(s_[pos_]))) ++pos_;
    std::string t = s_.substr(start, pos_ - start);
    errno = 0;
    char *end = nullptr;
    long long v = std::strtoll(t.c_str(), &end, 10);
    if (t.empty() || *end || errno == ERANGE) {
      pos_ = start;
      error("expected an integer");
    }
    return v;
  }

  // A numeric literal as written: returns the text and whether it is a float.
  std::pair<std::string, bool> parseNumberText() {
    skipWs();
    size_t start = pos_;
    if (pos_ < s_.size() && (s_[pos_] == '-' || s_[pos_] == '+')) ++pos_;
    if (s_.compare(pos_, 3, "nan") == 0 || s_.compare(pos_, 3, "inf") == 0) {
      pos_ += 3;
      return {s_.substr(start, pos_ - start), true};
    }
    bool isFloatLit = false;
    while (pos_ < s_.size()) {
      char c = s_[pos_];
      if (isdigit(static_cast<unsigned char>(c))) {
        ++pos_;
      } else if (c == '.' || c == 'e' || c == 'E') {
        isFloatLit = true;
        ++pos_;
        if ((c == 'e' || c == 'E') && pos_ < s_.size() && (s_[pos_] == '-' || s_[pos_] == '+')) ++pos_;
      } else {
        break;
      }
    }
    if (pos_ == start) error("expected a number");
    return {s_.substr(start, pos_ - start), isFloatLit};
  }
  static double toDouble(const std::string &t) {
    if (t == "nan" || t == "+nan" || t == "-nan") return std::nan("");
    if (t == "inf" || t == "+inf") return INFINITY;
    if (t == "-inf") return -INFINITY;
    return std::strtod(t.c_str(), nullptr);
  }

  // dim := ['-'] term (('+'|'-') term)*, term := INT ['*' NAME] | NAME | '?'
  Dim parseDim() {
    if (accept('?')) return Dim::unknown();
    size_t start = pos_;
    try {
      // The printer puts a negative term first when the dim has no positive
      // one before it ("-n+2*m", "-3"): a leading minus (found by fuzzing).
      Dim d = 0;
      if (peek() == '-') {
        ++pos_;
        d = d - parseDimTerm();
      } else {
        d = parseDimTerm();
      }
      for (;;) {
        if (accept('+'))
          d = d + parseDimTerm();
        else if (peek() == '-') {
          ++pos_;
          d = d - parseDimTerm();
        } else
          return d;
      }
    } catch (const Error &e) {
      // Dim arithmetic overflow: say where. (Our own errors already do.)
      if (std::string(e.what()).rfind(file_ + ":", 0) == 0) throw;
      pos_ = start;
      error(e.what());
    }
  }
  Dim parseDimTerm() {
    if (isdigit(static_cast<unsigned char>(peek()))) {
      int64_t c = parseInt();
      if (accept('*')) {
        std::string sym = parseBare();
        if (!isalpha(static_cast<unsigned char>(sym[0])) && sym[0] != '_') error("bad dim '" + sym + "'");
        return Dim::symbol(sym) * Dim(c);
      }
      return Dim(c);
    }
    std::string sym = parseBare();
    if (!isalpha(static_cast<unsigned char>(sym[0])) && sym[0] != '_') error("bad dim '" + sym + "'");
    return Dim::symbol(sym);
  }

  DType parseDTypeName() {
    size_t start = pos_;
    std::string n = parseBare();
    auto dt = parseDType(n);
    if (!dt) {
      pos_ = start;
      error("unknown element type '" + n + "'");
    }
    return *dt;
  }

  TensorType parseType() {
    DType dt = parseDTypeName();
    expect('[');
    if (accept('*')) {
      expect(']');
      return TensorType::unranked(dt);
    }
    std::vector<Dim> dims;
    if (!accept(']')) {
      do dims.push_back(parseDim());
      while (accept(','));
      expect(']');
    }
    return TensorType(dt, dims);
  }

  Tensor parseTensor() {
    expectWord("dense");
    expect('<');
    size_t typePos = pos_;
    TensorType t = parseType();
    if (!t.isStatic()) {
      pos_ = typePos;
      error("a tensor literal needs a static shape");
    }
    std::vector<int64_t> shape;
    for (const Dim &d : t.dims) {
      if (d.value() < 0) error("negative dim in tensor literal");
      shape.push_back(d.value());
    }
    // Every element takes at least one character of text, so a type that
    // claims more elements than the rest of the file holds is refused before
    // anything is allocated (f32[1000000000000] would otherwise exhaust memory).
    std::optional<int64_t> numel = t.numElements();  // nullopt on overflow
    if (!numel || *numel > static_cast<int64_t>(s_.size() - pos_)) {
      pos_ = typePos;
      error("tensor literal of type " + t.str() + " has more elements than the text holds");
    }
    Tensor result(t.dtype, shape);
    expect(':');
    skipWs();
    if (s_.compare(pos_, 3, "...") == 0)
      error("this tensor was elided when printed; print without elision to parse it");
    if (s_.compare(pos_, 2, "0x") == 0) {
      pos_ += 2;
      size_t n = result.nbytes();
      if (pos_ + 2 * n > s_.size()) error("hex tensor data is shorter than its type");
      auto *p = static_cast<unsigned char *>(result.raw());
      for (size_t i = 0; i < n; ++i) {
        auto hexval = [&](char c) -> int {
          if (c >= '0' && c <= '9') return c - '0';
          if (c >= 'A' && c <= 'F') return c - 'A' + 10;
          if (c >= 'a' && c <= 'f') return c - 'a' + 10;
          error("bad hex digit in tensor data");
        };
        p[i] = static_cast<unsigned char>(hexval(s_[pos_ + 2 * i]) * 16 + hexval(s_[pos_ + 2 * i + 1]));
      }
      pos_ += 2 * n;
      if (pos_ < s_.size() && isxdigit(static_cast<unsigned char>(s_[pos_])))
        error("hex tensor data is longer than its type");
    } else {
      for (int64_t i = 0; i < result.numel(); ++i) {
        if (i) expect(',');
        auto [text, isFloatLit] = parseNumberText();
        if (isFloat(t.dtype)) {
          double v = toDouble(text);
          result.setDouble(i, t.dtype == DType::F64 ? v : static_cast<float>(v));
        } else if (isFloatLit) {
          error("float literal in an integer tensor");
        } else if (t.dtype == DType::U64) {
          result.data<uint64_t>()[i] = std::strtoull(text.c_str(), nullptr, 10);
        } else {
          int64_t v = std::strtoll(text.c_str(), nullptr, 10);
          if (t.dtype == DType::Bool)
            result.data<bool>()[i] = v != 0;
          else
            result.setDouble(i, static_cast<double>(v));
          if (t.dtype == DType::I64) result.data<int64_t>()[i] = v;  // exact beyond 2^53
        }
      }
    }
    expect('>');
    return result;
  }

  template <typename T, typename F>
  std::vector<T> parseListTail(F &&elem) {
    std::vector<T> r;
    if (accept(']')) return r;
    do r.push_back(elem());
    while (accept(','));
    expect(']');
    return r;
  }

  Attribute parseAttribute() {
    char c = peek();
    if (c == '"') return parseString();
    if (peekWord("dense")) return parseTensor();
    for (const char *kind : {"ints", "floats", "strings"}) {
      if (peekWord(kind)) {
        expectWord(kind);
        expect('[');
        expect(']');
        if (kind[0] == 'i') return std::vector<int64_t>{};
        if (kind[0] == 'f') return std::vector<double>{};
        return std::vector<std::string>{};
      }
    }
    if (accept('[')) {
      char first = peek();
      if (first == '"') return parseListTail<std::string>([&] { return parseString(); });
      // Decide ints vs floats from the literals: any float literal makes it floats.
      size_t save = pos_;
      bool anyFloat = false;
      do anyFloat |= parseNumberText().second;
      while (accept(','));
      pos_ = save;
      if (anyFloat) return parseListTail<double>([&] { return toDouble(parseNumberText().first); });
      return parseListTail<int64_t>([&] { return parseInt(); });
    }
    if (isalpha(static_cast<unsigned char>(c)) && !peekWord("nan") && !peekWord("inf"))
      return parseDTypeName();
    auto [text, isFloatLit] = parseNumberText();
    if (isFloatLit) return toDouble(text);
    errno = 0;
    int64_t v = std::strtoll(text.c_str(), nullptr, 10);
    if (errno == ERANGE) error("integer out of range");
    return v;
  }

  Value *parseUse(Graph &g) {
    if (accept('_')) return nullptr;
    expect('%');
    size_t at = pos_;
    std::string n = parseName();
    Value *v = g.findValue(n);
    if (!v) {
      pos_ = at;
      for (const Graph *outer : enclosing_)
        if (outer->findValue(n))
          error("%" + n +
                " is defined outside this body; a body reads only its inputs (pass it as an operand)");
      error("use of undefined value %" + n);
    }
    return v;
  }

  void parseOp(Graph &g) {
    std::vector<std::string> results;
    do {
      expect('%');
      results.push_back(parseName());
    } while (accept(','));
    expect('=');
    std::string kind = parseName();
    expect('(');
    std::vector<Value *> operands;
    if (!accept(')')) {
      do operands.push_back(parseUse(g));
      while (accept(','));
      expect(')');
    }
    std::map<std::string, Attribute> attrs;
    if (accept('{')) {
      do {
        std::string k = parseName();
        expect('=');
        if (attrs.count(k)) error("attribute '" + k + "' given twice");
        attrs[k] = parseAttribute();
      } while (accept(','));
      expect('}');
    }
    expect(':');
    std::vector<std::pair<std::string, TensorType>> outs;
    for (size_t i = 0; i < results.size(); ++i) {
      if (i) expect(',');
      if (g.findValue(results[i])) error("value %" + results[i] + " is defined twice");
      outs.push_back({results[i], parseType()});
    }
    Op *op = g.addOp(kind, operands, attrs, outs);
    while (accept('{')) op->regions.push_back(parseRegion(g));
  }
};

}  // namespace

std::unique_ptr<Graph> parseGraph(const std::string &text, const std::string &filename) {
  return Parser(text, filename).parse();
}

std::unique_ptr<Graph> parseGraphFile(const std::string &path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, ": cannot open file");
  std::stringstream ss;
  ss << in.rdbuf();
  return parseGraph(ss.str(), path);
}

}  // namespace etac
