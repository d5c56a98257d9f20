// Facts about a value that the fusion passes ask for again and again: the
// constant behind it, its integer elements when they are known, whether it
// is computed from another value. One definition for every pass file.
#pragma once

#include <optional>
#include <set>
#include <vector>

#include "etac/ir/Graph.h"
#include "etac/ir/OpKinds.h"

namespace etac {

// constantOf(v), the tensor behind a Constant's result, is etac/ir/Graph.h's.

// The integer elements of a constant, or of a shape computation whose
// elements are all known (e.g. Gather(Shape(x), -1) of a static dim).
inline std::optional<std::vector<int64_t>> constInts(const Value *v) {
  if (const Tensor *t = constantOf(v)) {
    if (isFloat(t->dtype())) return std::nullopt;
    return t->toInts();
  }
  if (!v || !v->shapeValue) return std::nullopt;
  std::vector<int64_t> r;
  for (const Dim &d : *v->shapeValue) {
    if (!d.isConstant()) return std::nullopt;
    r.push_back(d.value());
  }
  return r;
}

// Whether v is computed from x (within one graph).
inline bool dependsOn(const Value *v, const Value *x) {
  std::vector<const Value *> work{v};
  std::set<const Value *> seen;
  while (!work.empty()) {
    const Value *w = work.back();
    work.pop_back();
    if (!w || !seen.insert(w).second) continue;
    if (w == x) return true;
    if (w->producer)
      for (const Value *in : w->producer->inputs) work.push_back(in);
  }
  return false;
}

}  // namespace etac
