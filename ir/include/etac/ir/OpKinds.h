// Checked names of the op kinds, for code that matches ops by kind (fusion
// patterns, kernel writers): `op.kind == kind::Softmax`, never a string
// literal, so a misspelt kind does not compile. OpKinds.def lists every kind
// the registry defines; tests/unit/OpRegistryTest.cpp checks that the two
// agree both ways.
#pragma once

#include <string>

namespace etac::kind {

#define ETAC_OP_KIND(K) inline const std::string K = #K;
#include "etac/ir/OpKinds.def"
#undef ETAC_OP_KIND

}  // namespace etac::kind
