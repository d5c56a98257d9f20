#include "etac/passes/IlsaSpec.h"

#include <charconv>
#include <limits>
#include <map>
#include <set>

#include "etac/ir/Error.h"

namespace etac {

namespace {

std::string trim(const std::string &s) {
  size_t b = s.find_first_not_of(" \t\n\r\f\v"), e = s.find_last_not_of(" \t\n\r\f\v");
  return b == std::string::npos ? "" : s.substr(b, e - b + 1);
}

// Python's int()/float() accept one leading '+'; from_chars does not.
const char *skipPlus(const std::string &s) {
  bool plus = s.size() > 1 && s[0] == '+' && s[1] != '-' && s[1] != '+';
  return s.c_str() + (plus ? 1 : 0);
}

// The whole string as a number of type T (decimal; for doubles also the
// exponent form, inf and nan, as Python's float() reads them), or throws.
template <typename T>
T number(const std::string &key, const std::string &v, const std::string &text) {
  T x{};
  const char *end = v.c_str() + v.size();
  std::from_chars_result r = std::from_chars(skipPlus(v), end, x);
  if (v.empty() || r.ec != std::errc() || r.ptr != end)
    fail("bad number in --ilsa '", text, "': ", key, "='", v, "'");
  return x;
}

}  // namespace

IlsaSpec parseIlsaSpec(const std::string &text) {
  std::map<std::string, std::string> kv;
  size_t start = 0;
  while (true) {
    size_t comma = text.find(',', start);
    std::string part = text.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    // As the reference: the item is stripped, split at its first '='; the
    // value (but not the key) is stripped again after the emptiness check.
    std::string item = trim(part);
    size_t eq = item.find('=');
    if (eq == std::string::npos || eq + 1 == item.size())
      fail("malformed --ilsa item '", part, "' in '", text, "' (expected key=value)");
    std::string key = item.substr(0, eq);
    if (kv.count(key)) fail("malformed --ilsa item '", part, "' in '", text, "': duplicate key '", key, "'");
    kv[key] = trim(item.substr(eq + 1));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  const std::set<std::string> known = {"layer", "prune", "recycle", "strategy", "seed"};
  std::string unknown;
  for (const auto &[k, v] : kv)
    if (!known.count(k)) unknown += (unknown.empty() ? "'" : ", '") + k + "'";
  if (!unknown.empty()) fail("unknown --ilsa key(s) ", unknown, " in '", text, "'");
  if (!kv.count("layer") || !kv.count("prune")) fail("--ilsa needs layer= and prune=: '", text, "'");

  IlsaSpec s;
  int64_t layer = number<int64_t>("layer", kv["layer"], text);
  if (layer > std::numeric_limits<int>::max())
    fail("bad number in --ilsa '", text, "': layer='", kv["layer"], "'");
  s.layer = static_cast<int>(std::max<int64_t>(layer, std::numeric_limits<int>::min()));
  s.prune = number<double>("prune", kv["prune"], text);
  if (kv.count("recycle")) s.recycle = number<double>("recycle", kv["recycle"], text);
  if (kv.count("strategy")) s.strategy = kv["strategy"];
  if (kv.count("seed")) s.seed = number<int64_t>("seed", kv["seed"], text);

  if (layer < 1) fail("--ilsa layer must be >= 1: '", text, "'");
  if (!(s.prune >= 0 && s.prune <= 1 && s.recycle >= 0 && s.recycle <= 1))
    fail("--ilsa prune and recycle must be in [0, 1]: '", text, "'");
  if (!isIlsaStrategy(s.strategy)) {
    std::string all;
    for (const std::string &name : ilsaStrategies()) all += (all.empty() ? "" : ", ") + name;
    fail("--ilsa strategy must be one of ", all, ": '", text, "'");
  }
  return s;
}

}  // namespace etac
