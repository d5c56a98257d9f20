// Fuzzes the .etair parser. A graph that parses must also print and parse
// back: the printer's output is exactly what the parser is meant to accept.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "etac/ir/Error.h"
#include "etac/ir/Parser.h"
#include "etac/ir/Printer.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  std::string text(reinterpret_cast<const char *>(data), size);
  std::unique_ptr<etac::Graph> g;
  try {
    g = etac::parseGraph(text, "fuzz.etair");
  } catch (const etac::Error &) {
    return 0;
  }
  std::string printed = etac::printGraph(*g);
  try {
    etac::parseGraph(printed, "printed.etair");
  } catch (const etac::Error &e) {
    fprintf(stderr, "printed graph does not parse back: %s\n%s\n", e.what(), printed.c_str());
    abort();
  }
  return 0;
}
