// Attention over packed q, k and v (the pack-qkv pass): with the attribute
// {packed = [wq, wk, wv]}, operand 0 is the [B, L, wq + wk + wv] result of
// one product whose column blocks [0, wq), [wq, wq + wk) and [wq + wk, end)
// are q, k and v; operands 1 and 2 are absent. The op's type function, cost,
// evaluator and kernel, and every pass that reads q, k or v, ask these.
#pragma once

#include <array>
#include <cstdint>
#include <optional>

#include "etac/ir/Graph.h"

namespace etac {

struct PackedQkv {
  std::array<int64_t, 3> width{}, offset{};  // columns of q, k, v in operand 0
};

// The packing of an Attention op, or nullopt when q, k, v are its operands.
std::optional<PackedQkv> packedQkv(const Op &op);

// The operand that holds q (which = 0), k (1) or v (2).
size_t qkvOperand(const Op &op, int which);

// The type q, k or v would have as an operand of its own: `t` (operand 0's
// type) with the last dim replaced by the block's width.
TensorType qkvType(const TensorType &t, const PackedQkv &p, int which);

}  // namespace etac
