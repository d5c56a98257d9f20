// Lets a kernel's fixed-size temporaries live on the stack.
//
// Halide's bounds inference gives a Func computed inside a loop extents that
// are lets (`let acc.m.extent_realized = 12`), and CodeGen_Posix only puts an
// Allocate on the stack when its extents are literal constants. So a
// register block of a fused Linear, 1.5 KiB, went through halide_malloc once
// per block: 136,000 calls per run of the bench model, each a lock cmpxchg
// in the scratch pool (2 % of the run). This pass substitutes lets whose
// value is a constant into the extents of the Allocates in their scope.
#pragma once

#include <Halide.h>

namespace etac::codegen {

// A custom lowering pass (Halide::Pipeline::add_custom_lowering_pass owns it).
Halide::Internal::IRMutator *makeConstantExtentsPass();

}  // namespace etac::codegen
