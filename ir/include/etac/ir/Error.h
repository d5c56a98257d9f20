// Errors: every layer of the compiler reports user-facing problems by throwing
// etac::Error with a complete one-line message. The driver catches it, prints
// it to stderr and exits non-zero; nothing below the driver prints or exits.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace etac {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string &msg) : std::runtime_error(msg) {}
};

// Builds a message from streamable parts: fail("dim ", d, " is negative").
template <typename... Args>
[[noreturn]] void fail(const Args &...args) {
  std::ostringstream os;
  (os << ... << args);
  throw Error(os.str());
}

template <typename... Args>
void check(bool cond, const Args &...args) {
  if (!cond) fail(args...);
}

}  // namespace etac
