// Helpers of a generated library's run(): buffer views for the Halide kernels
// and the runtime fallbacks, and the error messages of argument checks.
// Included by the generated NAME.cpp inside `namespace NAME { namespace {`,
// after the headers it needs (HalideRuntime.h, etac/runtime/Fallbacks.h,
// <mutex>, <cstdio>, <string>) and the types of Types.inc.

// Halide's view of a dense row-major buffer: dim 0 is the innermost axis.
[[maybe_unused]] halide_buffer_t hbuf(void *data, halide_type_t type, int rank, const int64_t *shape,
                                      halide_dimension_t *dims) {
  int64_t stride = 1;
  for (int i = 0; i < rank; ++i) {
    int64_t extent = shape[rank - 1 - i];
    dims[i] = halide_dimension_t(0, int32_t(extent), int32_t(stride));
    stride *= extent;
  }
  halide_buffer_t b{};
  b.host = static_cast<uint8_t *>(data);
  b.type = type;
  b.dimensions = rank;
  b.dim = dims;
  return b;
}

// The runtime fallbacks' view of the same buffer.
[[maybe_unused]] etac::rt::Buf rb(void *data, int rank, const int64_t *shape, size_t elemSize) {
  etac::rt::Buf b;
  b.data = data;
  b.rank = rank;
  for (int i = 0; i < rank; ++i) b.shape[i] = shape[i];
  b.elemSize = elemSize;
  return b;
}

[[maybe_unused]] Tensor tensor(const void *data, DType dtype, int rank, const int64_t *shape, size_t bytes) {
  Tensor t;
  t.data = data;
  t.dtype = dtype;
  t.rank = rank;
  for (int i = 0; i < rank; ++i) t.shape[i] = shape[i];
  t.bytes = bytes;
  return t;
}

// A tensor of zero elements may come without data.
[[maybe_unused]] bool empty_shape(const Tensor &t) {
  for (int i = 0; i < t.rank && i < 8; ++i)
    if (t.shape[i] == 0) return true;
  return false;
}

[[maybe_unused]] Status bytes_error(const char *what, const char *name, size_t got, size_t need) {
  return Status::error(std::string(what) + " '" + name + "' has " + std::to_string(got) +
                       " bytes, its shape needs " + std::to_string(need));
}

[[maybe_unused]] Status dim_error(const char *input, int axis, int64_t got, const char *expected,
                                  int64_t want) {
  return Status::error(std::string("input '") + input + "' has dim " + std::to_string(axis) + " = " +
                       std::to_string(got) + ", expected " + expected + " = " + std::to_string(want));
}

// Halide's own message for a failing kernel (its default handler would
// abort the process): kept here and reported as the run's Status.
std::mutex g_halide_error_mu;
char g_halide_error[512];

[[maybe_unused]] void etac_halide_error(void *, const char *msg) {
  std::lock_guard<std::mutex> lock(g_halide_error_mu);
  std::snprintf(g_halide_error, sizeof g_halide_error, "%s", msg ? msg : "");
}

[[maybe_unused]] Status kernel_error(const char *op, int code) {
  std::string why;
  {
    std::lock_guard<std::mutex> lock(g_halide_error_mu);
    why = g_halide_error;
    g_halide_error[0] = 0;
  }
  while (!why.empty() && (why.back() == '\n' || why.back() == ' ')) why.pop_back();
  return Status::error(std::string("kernel for ") + op + " failed with Halide error " + std::to_string(code) +
                       (why.empty() ? "" : ": " + why));
}
