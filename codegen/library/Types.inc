// The value types of a generated library's API. Pasted by etac (codegen/lib/Emit.cpp)
// into the generated header inside the model's namespace, so that the header is
// self-contained and two libraries can be linked into one program; it therefore
// includes nothing itself (the header includes <cstddef>, <cstdint> and <string>).

enum class DType : int { f32, f64, f16, bf16, i8, i16, i32, i64, u8, u16, u32, u64, boolean };
const char *dtype_name(DType t);

// A dense row-major tensor the caller owns. bytes: the size of the memory
// at data; 0 = unknown (then the shape is trusted).
struct Tensor {
  const void *data = nullptr;
  DType dtype = DType::f32;
  int rank = 0;
  int64_t shape[8] = {};
  size_t bytes = 0;
};

// Memory of the caller's an output is copied into.
struct OutputBuffer {
  void *data = nullptr;
  size_t bytes = 0;
};

struct Status {
  bool ok = true;
  std::string message;  // what is wrong, when !ok
  explicit operator bool() const { return ok; }
  static Status error(std::string m) { return {false, std::move(m)}; }
};

// An input or output: name, dtype, rank, shape with symbolic dims ("[1,text_len+96,128]").
struct TensorInfo {
  const char *name;
  DType dtype;
  int rank;
  const char *shape;
};
