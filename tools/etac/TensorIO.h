// Conversion between the runtime's .npy arrays and IR tensors.
#pragma once

#include <string>

#include "etac/ir/Tensor.h"

namespace etac {

Tensor readNpyTensor(const std::string &path);  // throws etac::Error
void writeNpyTensor(const std::string &path, const Tensor &t);

}  // namespace etac
