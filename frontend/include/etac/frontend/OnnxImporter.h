// The ONNX frontend: reads a .onnx file (with its external data) into etac's
// IR. Supported: the default ONNX domain at opsets 13-17 (older opsets are
// upgraded to 13 with ONNX's own version converter first), every op the IR
// registry defines, symbolic input dims (dim_param) as IR symbols.
#pragma once

#include <memory>
#include <string>

#include "etac/ir/Graph.h"

namespace etac {

constexpr int kMinOpset = 13;
constexpr int kMaxOpset = 17;

struct ImportOptions {
  // Map external data files (read-only, lazily paged in). Off: external
  // initializers become placeholder tensors of the right type (contents
  // unknown, never folded or merged; Tensor::placeholder), for analysing
  // models whose weights are absent or too big to touch.
  bool loadExternalData = true;
};

// Imports the model at `path`. Every problem is reported as one etac::Error
// whose message starts with the file name; an unsupported model gets a
// single error listing every unsupported op type with a node that uses it.
std::unique_ptr<Graph> importOnnx(const std::string &path, const ImportOptions &opts = {});

// Reads a serialized ONNX TensorProto (the test data format: input_0.pb).
Tensor readOnnxTensorFile(const std::string &path);

}  // namespace etac
