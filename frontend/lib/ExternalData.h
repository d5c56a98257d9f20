// Safe access to ONNX external data: the location must stay inside the
// model's folder (no absolute paths, no "..", no symlink or hard link leading
// out), and offset/length must lie within the file. Files are mapped
// read-only once and shared by all tensors that live in them.
#pragma once

#include <map>
#include <memory>
#include <string>

namespace etac::onnx_import {

struct MappedFile {
  const unsigned char *data = nullptr;
  size_t size = 0;
  ~MappedFile();
};

class ExternalDataResolver {
 public:
  explicit ExternalDataResolver(const std::string &modelPath);
  // Returns the mapping of `location` (as written in the model); `what` names
  // the tensor in error messages ("model.onnx: initializer 'w'"). Throws
  // etac::Error.
  std::shared_ptr<MappedFile> open(const std::string &location, const std::string &what);

 private:
  std::string modelDir_;  // canonical folder of the model
  std::map<std::string, std::shared_ptr<MappedFile>> files_;
};

}  // namespace etac::onnx_import
