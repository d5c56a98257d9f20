// The generated library's model-independent code (codegen/library/), compiled
// here as it is in every generated NAME.cpp: inside a model's namespace.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <mutex>
#include <string>
#include <vector>

#include "HalideRuntime.h"
#include "etac/runtime/Fallbacks.h"

namespace libtest {
#include "Types.inc"
namespace {
struct ProfStep {
  const char *op, *kernel, *schedule;
};
const ProfStep kProfSteps[] = {
    {"%a = Linear", "k_linear", "s1"}, {"%b = Add", "k_add", "s2"}, {"%c = Linear", "k_linear", "s1"}};
constexpr int kProfNumSteps = 3;
#include "Profile.inc"
#include "Support.inc"
}  // namespace
}  // namespace libtest

namespace {

using namespace libtest;

TEST(GeneratedLibrary, HalideBufferIsRowMajorWithDimZeroInnermost) {
  float data[24];
  int64_t shape[] = {2, 3, 4};
  halide_dimension_t dims[3];
  halide_buffer_t b = hbuf(data, halide_type_t(halide_type_float, 32), 3, shape, dims);
  EXPECT_EQ(b.dimensions, 3);
  EXPECT_EQ(b.host, reinterpret_cast<uint8_t *>(data));
  int expectExtent[] = {4, 3, 2}, expectStride[] = {1, 4, 12};
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(b.dim[i].min, 0);
    EXPECT_EQ(b.dim[i].extent, expectExtent[i]) << "dim " << i;
    EXPECT_EQ(b.dim[i].stride, expectStride[i]) << "dim " << i;
  }
}

TEST(GeneratedLibrary, TensorsAndEmptyShapes) {
  int64_t shape[] = {3, 0, 5};
  Tensor t = tensor(nullptr, DType::i64, 3, shape, 0);
  EXPECT_EQ(t.dtype, DType::i64);
  EXPECT_EQ(t.shape[2], 5);
  EXPECT_TRUE(empty_shape(t));
  shape[1] = 2;
  EXPECT_FALSE(empty_shape(tensor(nullptr, DType::f32, 3, shape, 0)));
  etac::rt::Buf r = rb(nullptr, 3, shape, 4);
  EXPECT_EQ(r.rank, 3);
  EXPECT_EQ(r.shape[1], 2);
  EXPECT_EQ(r.elemSize, 4u);
}

TEST(GeneratedLibrary, ArgumentErrorsNameWhatIsWrong) {
  Status b = bytes_error("input", "images", 12, 48);
  EXPECT_FALSE(b);
  EXPECT_EQ(b.message, "input 'images' has 12 bytes, its shape needs 48");
  EXPECT_EQ(dim_error("text", 1, 300, "text_len max", 256).message,
            "input 'text' has dim 1 = 300, expected text_len max = 256");
}

TEST(GeneratedLibrary, KernelErrorCarriesHalidesMessageOnce) {
  etac_halide_error(nullptr, "Input buffer b0 is accessed at 9, which is beyond the max (7)\n");
  EXPECT_EQ(kernel_error("%y = Linear(%x, %w)", -3).message,
            "kernel for %y = Linear(%x, %w) failed with Halide error -3: Input buffer b0 is accessed at 9, "
            "which is "
            "beyond the max (7)");
  // The message was consumed: a later failure without one says only the code.
  EXPECT_EQ(kernel_error("%z = Add", -1).message, "kernel for %z = Add failed with Halide error -1");
}

TEST(GeneratedLibrary, ProfileGroupsCallsOfAKernelAndSortsByTime) {
  ProfileData d;
  EXPECT_EQ(profileReport(d, 10), "profile: no run yet\n");
  d.runs = 2;
  d.ms[0] = 2.0, d.ms[1] = 6.0, d.ms[2] = 8.0;  // per run: 1, 3, 4 ms
  d.flops[0] = 2e9, d.flops[1] = -1, d.flops[2] = 4e9;
  std::string r = profileReport(d, 10);
  EXPECT_NE(r.find("2 runs, 8.000 ms per run in the 3 steps; 3 GFLOP per run"), std::string::npos) << r;
  // k_linear: steps 0 and 2, 5 ms and 3 GFLOP per run = 600 GFLOP/s; before k_add (3 ms, unknown FLOPs).
  size_t linear = r.find("600.0      2  k_linear: s1"), add = r.find("-      1  k_add: s2");
  ASSERT_NE(linear, std::string::npos) << r;
  ASSERT_NE(add, std::string::npos) << r;
  EXPECT_LT(linear, add);
  // Steps by time: 2 (4 ms), 1 (3 ms), 0 (1 ms); top = 1 keeps the first of each table.
  std::string one = profileReport(d, 1);
  EXPECT_NE(one.find("k_linear: s1"), std::string::npos);
  EXPECT_EQ(one.find("k_add: s2"), std::string::npos) << one;
  EXPECT_NE(one.find("2  %c = Linear [k_linear]"), std::string::npos) << one;
}

}  // namespace
