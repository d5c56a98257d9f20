#include "etac/ir/Dot.h"

#include <map>

namespace etac {

namespace {
std::string escape(const std::string &s) {
  std::string r;
  for (char c : s) {
    if (c == '"' || c == '\\') r += '\\';
    r += c;
  }
  return r;
}
}  // namespace

void printDot(std::ostream &os, const Graph &g) {
  os << "digraph \"" << escape(g.name) << "\" {\n  node [fontname=\"monospace\", fontsize=10];\n";
  std::map<const Value *, std::string> source;  // node id that defines a value
  for (size_t i = 0; i < g.inputs.size(); ++i) {
    std::string id = "in" + std::to_string(i);
    source[g.inputs[i]] = id;
    os << "  " << id << " [shape=ellipse, label=\"%" << escape(g.inputs[i]->name) << "\\n"
       << g.inputs[i]->type.str() << "\"];\n";
  }
  for (size_t i = 0; i < g.ops().size(); ++i) {
    const Op &op = *g.ops()[i];
    std::string id = "op" + std::to_string(i);
    for (const Value *v : op.outputs) source[v] = id;
    std::string label = op.kind;
    // A block is one node, labelled with what it is and its size, not a
    // cluster: outlining is there to show the model's structure at a glance
    // (a dozen layers, not thousands of ops); its body's own dump is the
    // place for the inside.
    if (op.kind == "Block")
      label += " " + escape(op.getString("block", "?")) + " " + std::to_string(op.getInt("index", 0)) +
               "\\n(" + std::to_string(op.regions.empty() ? 0 : countOps(*op.regions[0], true, false)) +
               " ops)";
    for (const Value *v : op.outputs) label += "\\n%" + escape(v->name) + ": " + v->type.str();
    os << "  " << id << " [shape="
       << (op.kind == "Constant" ? "note"
           : op.kind == "Block"  ? "box3d"
                                 : "box")
       << ", label=\"" << label << "\"];\n";
    for (const Value *in : op.inputs)
      if (in) os << "  " << source[in] << " -> " << id << ";\n";
  }
  for (size_t i = 0; i < g.outputs.size(); ++i) {
    os << "  out" << i << " [shape=ellipse, label=\"return\"];\n";
    os << "  " << source[g.outputs[i]] << " -> out" << i << ";\n";
  }
  os << "}\n";
}

}  // namespace etac
