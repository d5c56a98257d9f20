#include "ExternalData.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <climits>
#include <cstring>
#include <filesystem>

#include "etac/ir/Error.h"

namespace etac::onnx_import {

namespace fs = std::filesystem;

MappedFile::~MappedFile() {
  if (data && size) munmap(const_cast<unsigned char *>(data), size);
}

ExternalDataResolver::ExternalDataResolver(const std::string &modelPath) {
  std::error_code ec;
  fs::path dir = fs::path(modelPath).parent_path();
  if (dir.empty()) dir = ".";
  modelDir_ = fs::weakly_canonical(fs::absolute(dir, ec), ec).string();
}

std::shared_ptr<MappedFile> ExternalDataResolver::open(const std::string &location, const std::string &what) {
  auto bad = [&](const std::string &why) { fail(what, ": external data location '", location, "' ", why); };
  if (location.empty()) bad("is empty");
  if (location.find('\0') != std::string::npos) bad("contains a NUL byte");
  fs::path rel(location);
  if (rel.is_absolute() || location[0] == '/' || location[0] == '\\') bad("is an absolute path");
  for (const auto &part : rel)
    if (part == "..") bad("contains '..'");
  if (location.find('\\') != std::string::npos) bad("contains a backslash");

  auto it = files_.find(location);
  if (it != files_.end()) return it->second;

  fs::path full = fs::path(modelDir_) / rel;
  std::error_code ec;
  fs::path real = fs::canonical(full, ec);
  if (ec) bad("cannot be opened: " + ec.message());
  std::string realStr = real.string();
  if (realStr.compare(0, modelDir_.size(), modelDir_) != 0 ||
      (realStr.size() > modelDir_.size() && realStr[modelDir_.size()] != '/'))
    bad("resolves outside the model folder (through a symbolic link)");

  int fd = ::open(realStr.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
  if (fd < 0) bad(std::string("cannot be opened: ") + std::strerror(errno));
  struct stat st {};
  if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    bad("is not a regular file");
  }
  if (st.st_nlink > 1) {
    ::close(fd);
    bad("is a hard link (" + std::to_string(st.st_nlink) +
        " links); refusing data that may live outside the model folder");
  }
  auto mf = std::make_shared<MappedFile>();
  mf->size = static_cast<size_t>(st.st_size);
  if (mf->size) {
    void *p = mmap(nullptr, mf->size, PROT_READ, MAP_PRIVATE, fd, 0);
    if (p == MAP_FAILED) {
      ::close(fd);
      bad(std::string("cannot be mapped: ") + std::strerror(errno));
    }
    mf->data = static_cast<const unsigned char *>(p);
  }
  ::close(fd);
  files_[location] = mf;
  return mf;
}

}  // namespace etac::onnx_import
