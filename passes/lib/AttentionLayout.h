// A small layout algebra for fuse-attention: which element of a source
// tensor each element of a derived tensor reads, for the data-movement ops
// (Reshape, Transpose, Unsqueeze, Squeeze, Expand, Slice, Split, Gather of one
// index). Attention's operands are [B, L, H*d] activations; an export reaches
// its [B, H, L, d] (or bmm's [B*H, L, d]) heads through any chain of these
// ops, and the fusion must prove that the chain is exactly the head split.
//
// A Layout lists, per axis of the derived tensor, its atoms, major first: an
// atom is a run of `size` indices of one source axis with a stride (a source
// axis split by a Reshape becomes several atoms), or a broadcast (src < 0:
// Expand of a size-1 axis, GQA's repeat_kv). Size-1 atoms carry no index and
// are dropped. Indices fixed by a Slice, Split or Gather add to the offset of
// their source axis. An element of the derived tensor at indices (x_a) reads
// the source at, per source axis s, offset[s] + sum over atoms of s of
// index(atom) * stride.
#pragma once

#include <optional>
#include <set>
#include <string>
#include <vector>

#include "etac/ir/Graph.h"

namespace etac::layout {

struct Atom {
  int src = -1;  // source axis, -1 = broadcast
  Dim size;
  int64_t stride = 1;
  bool operator==(const Atom &o) const { return src == o.src && size == o.size && stride == o.stride; }
};

struct Layout {
  std::vector<std::vector<Atom>> axes;
  std::vector<int64_t> offset;  // per source axis
  std::vector<Dim> srcDims;

  // The identity layout of a source of these dims.
  static Layout identity(const std::vector<Dim> &dims);
  Dim axisSize(size_t a) const;
};

// The layout after one data-movement op applied to operand 0 (whose layout
// is `in`), or nullopt with a reason when the op is not one the algebra knows
// or its operands are not constant. `out` is the op's result (its type gives
// the dims of a Reshape).
std::optional<Layout> apply(const Layout &in, const Op &op, const Value &out, std::string &why);

// Whether `op` is a data-movement op apply() knows (the chains stop at others).
bool isMovement(const Op &op);

}  // namespace etac::layout
