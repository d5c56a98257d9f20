// The layout algebra of AttentionLayout.h.
#include "AttentionLayout.h"

#include "Values.h"
#include "etac/ir/OpKinds.h"

namespace etac::layout {

namespace {

bool isOne(const Dim &d) {
  return d.isConstant() && d.value() == 1;
}

// a = k * b for a constant k: k, or nullopt.
std::optional<int64_t> ratio(const Dim &a, const Dim &b) {
  if (a.isUnknown() || b.isUnknown()) return std::nullopt;
  if (b.isConstant()) {
    if (b.value() == 0) return std::nullopt;
    if (a.isConstant()) {
      if (a.value() % b.value()) return std::nullopt;
      return a.value() / b.value();
    }
    Dim q = a.divExact(b.value());
    return q.isConstant() ? std::optional<int64_t>(q.value()) : std::nullopt;
  }
  // b symbolic: a = k * b for the ratio of one symbol's coefficients.
  const auto &tb = b.terms();
  auto ta = a.terms().find(tb.begin()->first);
  if (ta == a.terms().end() || ta->second % tb.begin()->second) return std::nullopt;
  int64_t k = ta->second / tb.begin()->second;
  if (k < 1 || b * Dim(k) != a) return std::nullopt;
  return k;
}

void dropUnitAtoms(std::vector<Atom> &atoms) {
  std::vector<Atom> kept;
  for (const Atom &a : atoms)
    if (!isOne(a.size)) kept.push_back(a);
  atoms = kept;
}

int64_t normalize(int64_t axis, int64_t rank) {
  return axis < 0 ? axis + rank : axis;
}

// Regroups the atoms (major first) into axes of `dims`.
std::optional<Layout> reshape(const Layout &in, const std::vector<Dim> &dims, std::string &why) {
  std::vector<Atom> flat;
  for (const auto &ax : in.axes)
    for (const Atom &a : ax) flat.push_back(a);
  Layout out = in;
  out.axes.assign(dims.size(), {});
  size_t next = 0;
  for (size_t d = 0; d < dims.size(); ++d) {
    Dim rest = dims[d];
    while (!isOne(rest)) {
      if (next == flat.size()) {
        why = "a Reshape to " + dims[d].str() + " has no source index left";
        return std::nullopt;
      }
      Atom a = flat[next];
      if (a.size == rest) {
        out.axes[d].push_back(a);
        ++next;
        rest = Dim(1);
      } else if (auto k = ratio(rest, a.size)) {  // the axis takes the whole atom and more
        out.axes[d].push_back(a);
        ++next;
        rest = Dim(*k);
      } else if (auto k2 = ratio(a.size, rest)) {  // the axis takes the atom's major part
        out.axes[d].push_back({a.src, rest, a.stride * *k2});
        flat[next] = {a.src, Dim(*k2), a.stride};
        rest = Dim(1);
      } else {
        why = "a Reshape splits " + a.size.str() + " indices into " + rest.str();
        return std::nullopt;
      }
    }
  }
  if (next != flat.size()) {
    why = "a Reshape leaves source indices unplaced";
    return std::nullopt;
  }
  return out;
}

// Fixes [start, start + len) of axis a (one atom, or none when len is 1).
bool sliceAxis(Layout &l, size_t a, int64_t start, const Dim &len, std::string &why) {
  auto &atoms = l.axes[a];
  if (atoms.size() != 1 || atoms[0].src < 0) {
    if (atoms.empty() && start == 0) return true;
    why = "a Slice/Split/Gather of an axis made of " + std::to_string(atoms.size()) + " source runs";
    return false;
  }
  Atom &at = atoms[0];
  l.offset[at.src] += start * at.stride;
  at.size = len;
  dropUnitAtoms(atoms);
  return true;
}

}  // namespace

Layout Layout::identity(const std::vector<Dim> &dims) {
  Layout l;
  l.srcDims = dims;
  l.offset.assign(dims.size(), 0);
  for (size_t i = 0; i < dims.size(); ++i) {
    l.axes.push_back({{static_cast<int>(i), dims[i], 1}});
    dropUnitAtoms(l.axes.back());
  }
  return l;
}

Dim Layout::axisSize(size_t a) const {
  Dim n(1);
  for (const Atom &at : axes[a]) n = n * at.size;
  return n;
}

bool isMovement(const Op &op) {
  static const std::set<std::string> kinds = {"Reshape", "Transpose", "Unsqueeze", "Squeeze",
                                              "Expand",  "Slice",     "Split",     "Gather"};
  return kinds.count(op.kind) != 0;
}

std::optional<Layout> apply(const Layout &in, const Op &op, const Value &out, std::string &why) {
  const TensorType &t = out.type;
  if (!t.ranked) {
    why = op.kind + " result is unranked";
    return std::nullopt;
  }
  for (const Dim &d : t.dims)
    if (d.isUnknown()) {
      why = op.kind + " result has an unknown dim";
      return std::nullopt;
    }
  int64_t rank = static_cast<int64_t>(in.axes.size());
  Layout l = in;
  if (op.kind == kind::Reshape) return reshape(in, t.dims, why);
  if (op.kind == kind::Transpose) {
    std::vector<int64_t> perm;
    if (op.hasAttr("perm"))
      perm = op.getInts("perm");
    else
      for (int64_t i = rank - 1; i >= 0; --i) perm.push_back(i);
    if (static_cast<int64_t>(perm.size()) != rank) return std::nullopt;
    for (size_t i = 0; i < perm.size(); ++i) l.axes[i] = in.axes[normalize(perm[i], rank)];
    return l;
  }
  if (op.kind == kind::Unsqueeze || op.kind == kind::Squeeze) {
    // Both only add or remove size-1 axes: the atoms keep their order.
    return reshape(in, t.dims, why);
  }
  if (op.kind == kind::Expand) {
    // Right-aligned broadcast: new leading axes and size-1 axes become broadcasts.
    size_t orank = t.rank();
    if (orank < in.axes.size()) return std::nullopt;
    Layout e = in;
    e.axes.assign(orank, {});
    size_t lead = orank - in.axes.size();
    for (size_t i = 0; i < orank; ++i) {
      if (i >= lead) e.axes[i] = in.axes[i - lead];
      if (!isOne(t.dims[i]) && e.axes[i].empty()) e.axes[i].push_back({-1, t.dims[i], 0});
    }
    return e;
  }
  if (op.kind == kind::Slice) {
    auto st = constInts(op.input(1)), ax = op.input(3) ? constInts(op.input(3)) : std::nullopt;
    std::optional<std::vector<int64_t>> steps;
    if (op.input(4)) steps = constInts(op.input(4));
    if (!st || (op.input(3) && !ax) || (op.input(4) && !steps)) {
      why = "a Slice by non-constant bounds";
      return std::nullopt;
    }
    std::vector<int64_t> axes;
    if (ax)
      axes = *ax;
    else
      for (size_t i = 0; i < st->size(); ++i) axes.push_back(static_cast<int64_t>(i));
    for (size_t i = 0; i < axes.size(); ++i) {
      if (steps && (*steps)[i] != 1) {
        why = "a Slice with step " + std::to_string((*steps)[i]);
        return std::nullopt;
      }
      size_t a = static_cast<size_t>(normalize(axes[i], rank));
      int64_t s = (*st)[i];
      Dim full = in.axisSize(a);
      if (s < 0) {
        if (!full.isConstant()) return std::nullopt;
        s += full.value();
      }
      if (!sliceAxis(l, a, s, t.dims[a], why)) return std::nullopt;
    }
    return l;
  }
  if (op.kind == kind::Split) {
    size_t a = static_cast<size_t>(normalize(op.getInt("axis", 0), rank));
    int64_t start = 0;
    for (int r = 0; r < out.resultIndex; ++r) {
      const Dim &d = op.output(r)->type.dims[a];
      if (!d.isConstant()) return std::nullopt;
      start += d.value();
    }
    if (!sliceAxis(l, a, start, t.dims[a], why)) return std::nullopt;
    return l;
  }
  if (op.kind == kind::Gather) {
    auto idx = constInts(op.input(1));
    if (!idx || idx->size() != 1 || op.input(1)->type.rank() != 0) {
      why = "a Gather by a non-constant or non-scalar index";
      return std::nullopt;
    }
    size_t a = static_cast<size_t>(normalize(op.getInt("axis", 0), rank));
    int64_t i = (*idx)[0];
    if (i < 0) {
      Dim full = in.axisSize(a);
      if (!full.isConstant()) return std::nullopt;
      i += full.value();
    }
    if (!sliceAxis(l, a, i, Dim(1), why)) return std::nullopt;
    l.axes.erase(l.axes.begin() + static_cast<long>(a));
    return l;
  }
  why = op.kind + " is not a data-movement op";
  return std::nullopt;
}

}  // namespace etac::layout
