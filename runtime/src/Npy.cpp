#include "etac/runtime/Npy.h"

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>

namespace etac::rt {

namespace {
const char kMagic[] = "\x93NUMPY";
constexpr size_t kMaxHeader = 1 << 20;

struct DescrInfo {
  const char *descr;
  size_t size;
};
constexpr DescrInfo kDescrs[] = {
    {"<f4", 4}, {"<f8", 8}, {"<f2", 2}, {"|i1", 1}, {"<i2", 2}, {"<i4", 4},
    {"<i8", 8}, {"|u1", 1}, {"<u2", 2}, {"<u4", 4}, {"<u8", 8}, {"|b1", 1},
};

// Value of `key` in the header dict: the text after "'key':" up to the end
// of the value (a quoted string, a parenthesised tuple, or a word).
bool findValue(const std::string &h, const std::string &key, std::string &val) {
  size_t k = h.find("'" + key + "'");
  if (k == std::string::npos) return false;
  size_t c = h.find(':', k);
  if (c == std::string::npos) return false;
  size_t s = h.find_first_not_of(' ', c + 1);
  if (s == std::string::npos) return false;
  size_t e;
  if (h[s] == '\'')
    e = h.find('\'', s + 1);
  else if (h[s] == '(')
    e = h.find(')', s);
  else {
    // A word (True, False) ends at ',' or '}'; spaces before those are not part of it.
    e = h.find_first_of(",}", s);
    if (e == std::string::npos) return false;
    e = h.find_last_not_of(' ', e - 1);
  }
  if (e == std::string::npos || e < s) return false;
  val = h.substr(s, e - s + 1);
  return true;
}
}  // namespace

size_t npyElementSize(const std::string &descr) {
  for (const auto &d : kDescrs)
    if (descr == d.descr) return d.size;
  // numpy writes single-byte types with '|' but accept '<' too.
  if (descr == "<i1" || descr == "<u1" || descr == "<b1") return 1;
  return 0;
}

std::string parseNpy(const unsigned char *bytes, size_t size, NpyArray &out) {
  if (size < 10 || std::memcmp(bytes, kMagic, 6) != 0) return "not a .npy file (bad magic)";
  int major = bytes[6];
  size_t hlen, hstart;
  if (major == 1) {
    hlen = bytes[8] | (bytes[9] << 8);
    hstart = 10;
  } else if (major == 2 || major == 3) {
    if (size < 12) return "truncated .npy header";
    hlen = bytes[8] | (bytes[9] << 8) | (size_t(bytes[10]) << 16) | (size_t(bytes[11]) << 24);
    hstart = 12;
  } else {
    return "unsupported .npy format version " + std::to_string(major);
  }
  // numpy itself refuses headers over 10000 bytes by default; a header is a
  // small dict, so anything near this bound is not a real array file.
  if (hlen > kMaxHeader)
    return "the .npy header is " + std::to_string(hlen) + " bytes (at most " + std::to_string(kMaxHeader) +
           " accepted)";
  if (hlen > size - hstart) return "truncated .npy header";
  std::string h(reinterpret_cast<const char *>(bytes + hstart), hlen);

  std::string descr, order, shape;
  if (!findValue(h, "descr", descr) || !findValue(h, "fortran_order", order) || !findValue(h, "shape", shape))
    return "malformed .npy header";
  out.descr = descr.size() >= 2 ? descr.substr(1, descr.size() - 2) : "";
  if (out.descr.size() == 3 && out.descr[0] == '<' &&
      (out.descr[1] == 'i' || out.descr[1] == 'u' || out.descr[1] == 'b') && out.descr[2] == '1')
    out.descr[0] = '|';
  size_t esize = npyElementSize(out.descr);
  if (!esize) return "unsupported .npy dtype '" + out.descr + "'";
  if (order != "False") return "Fortran-order .npy arrays are not supported";

  out.shape.clear();
  size_t i = 1;  // skip '('
  int64_t numel = 1;
  while (i < shape.size()) {
    while (i < shape.size() && (shape[i] == ' ' || shape[i] == ',')) ++i;
    if (i >= shape.size() || shape[i] == ')') break;
    int64_t d = 0;
    size_t digits = 0;
    while (i < shape.size() && isdigit(static_cast<unsigned char>(shape[i]))) {
      if (d > (INT64_MAX - 9) / 10) return "dim overflows in .npy shape";
      d = d * 10 + (shape[i++] - '0');
      ++digits;
    }
    if (!digits) return "malformed .npy shape " + shape;
    if (d != 0 && numel > INT64_MAX / d) return "element count overflows in .npy shape";
    numel *= d;
    out.shape.push_back(d);
  }
  size_t dataStart = hstart + hlen;
  unsigned __int128 need = static_cast<unsigned __int128>(numel) * esize;
  if (need != size - dataStart) {
    // need is below 2^67 (numel < 2^63, at most 8 bytes each), beyond what to_string takes.
    std::string needStr = need > UINT64_MAX ? std::string("more than 2^64")
                                            : std::to_string(static_cast<unsigned long long>(need));
    return "data size " + std::to_string(size - dataStart) + " bytes does not match the shape (" + needStr +
           " bytes)";
  }
  out.data.assign(bytes + dataStart, bytes + size);
  return "";
}

std::string readNpy(const std::string &path, NpyArray &out) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return path + ": cannot open file";
  std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  std::string err = parseNpy(bytes.data(), bytes.size(), out);
  return err.empty() ? err : path + ": " + err;
}

std::string writeNpy(const std::string &path, const NpyArray &a) {
  std::string shape = "(";
  for (size_t i = 0; i < a.shape.size(); ++i)
    shape += std::to_string(a.shape[i]) + (a.shape.size() == 1 || i + 1 < a.shape.size() ? "," : "");
  shape += ")";
  std::string h = "{'descr': '" + a.descr + "', 'fortran_order': False, 'shape': " + shape + ", }";
  // Pad so that the data starts at a multiple of 64 bytes; header ends in '\n'.
  size_t total = 10 + h.size() + 1;
  h.append((64 - total % 64) % 64, ' ');
  h += '\n';
  std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    if (!f) return tmp + ": cannot create file";
    f.write(kMagic, 6);
    const unsigned char ver[4] = {1, 0, static_cast<unsigned char>(h.size() & 0xff),
                                  static_cast<unsigned char>(h.size() >> 8)};
    f.write(reinterpret_cast<const char *>(ver), 4);
    f.write(h.data(), static_cast<std::streamsize>(h.size()));
    f.write(reinterpret_cast<const char *>(a.data.data()), static_cast<std::streamsize>(a.data.size()));
    if (!f) {
      std::remove(tmp.c_str());
      return path + ": write failed";
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return path + ": cannot rename temporary file into place";
  }
  return "";
}

}  // namespace etac::rt
