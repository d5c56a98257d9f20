#include "TensorIO.h"

#include <cstring>

#include "etac/ir/Error.h"
#include "etac/runtime/Npy.h"

namespace etac {

namespace {
struct DescrMap {
  const char *descr;
  DType dtype;
};
constexpr DescrMap kMap[] = {
    {"<f4", DType::F32}, {"<f8", DType::F64}, {"<f2", DType::F16}, {"|i1", DType::I8},
    {"<i2", DType::I16}, {"<i4", DType::I32}, {"<i8", DType::I64}, {"|u1", DType::U8},
    {"<u2", DType::U16}, {"<u4", DType::U32}, {"<u8", DType::U64}, {"|b1", DType::Bool},
};
}  // namespace

Tensor readNpyTensor(const std::string &path) {
  rt::NpyArray a;
  std::string err = rt::readNpy(path, a);
  if (!err.empty()) throw Error(err);
  for (const auto &m : kMap) {
    if (a.descr != m.descr) continue;
    return Tensor::fromBytes(m.dtype, a.shape, a.data.data());
  }
  fail(path, ": .npy dtype '", a.descr, "' has no IR element type");
}

void writeNpyTensor(const std::string &path, const Tensor &t) {
  rt::NpyArray a;
  for (const auto &m : kMap)
    if (m.dtype == t.dtype()) a.descr = m.descr;
  if (a.descr.empty()) fail("cannot write ", dtypeName(t.dtype()), " tensors as .npy");
  a.shape = t.shape();
  const auto *p = static_cast<const unsigned char *>(t.raw());
  a.data.assign(p, p + t.nbytes());
  std::string err = rt::writeNpy(path, a);
  if (!err.empty()) throw Error(err);
}

}  // namespace etac
