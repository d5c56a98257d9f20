// `etac compile --profile`: the generated run() times every step (wall
// clock) and the library reports where the time goes, per kernel and per
// step, with GFLOP/s where the cost model (passes/CostModel.h) knows the
// op's FLOPs. This file writes the generated code for it; Emit.cpp calls it.
#pragma once

#include <string>

#include "Lower.h"

namespace etac::codegen {

// A C++ expression of the FLOPs of step `s` over run()'s d_<symbol>
// variables ("-1.0" when the cost model has no rule for the op, or its cost
// is not a polynomial of degree <= 2 in a single dynamic dim).
std::string stepFlopsExpr(const Step &s, const Program &p);

// The tables of a profiled library, for its anonymous namespace: per step
// its op (`stepDescriptions`), kernel and schedule, and the accumulated
// times (ProfileData of codegen/library/Profile.inc, held by Model::Impl as
// `prof`).
std::string profileTables(const Program &p, const std::vector<std::string> &stepDescriptions);

}  // namespace etac::codegen
