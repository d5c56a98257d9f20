// Compiles an .etair file like `etac compile`, but with one test kernel of
// its own - elementwise Add of two same-shaped f32 tensors, unscheduled - so
// the kernel half of the generated code (halide_buffer_t set-up, argument
// order, deduplication by key, the prebuilt objects in OUT's CMake project)
// is tested independently of the kernel library.
// usage: compile_with_test_kernels MODEL.etair OUT NAME [--profile]
#include <Halide.h>

#include <iostream>

#include "etac/codegen/Codegen.h"
#include "etac/ir/Error.h"
#include "etac/ir/Parser.h"
#include "etac/ir/Verifier.h"

using namespace etac;

namespace {

std::optional<codegen::HalideKernel> testKernel(const Op &op, const codegen::KernelOptions &) {
  if (op.kind != "Add" || op.input(0)->type != op.input(1)->type || op.input(0)->type.dtype != DType::F32)
    return std::nullopt;
  int rank = int(op.input(0)->type.rank());
  Halide::ImageParam a(Halide::Float(32), rank, "a"), b(Halide::Float(32), rank, "b");
  std::vector<Halide::Var> vars(rank);
  std::vector<Halide::Expr> at(vars.begin(), vars.end());
  Halide::Func f("add");
  f(at) = a(at) + b(at);
  codegen::HalideKernel k;
  k.key = "test.Add.f32.rank" + std::to_string(rank);
  k.opKind = "Add";
  k.pipeline = Halide::Pipeline(f);
  k.arguments = {a, b};
  k.schedule = "unscheduled (test kernel)";
  return k;
}

}  // namespace

int main(int argc, char **argv) {
  if (argc != 4 && !(argc == 5 && std::string(argv[4]) == "--profile")) {
    std::cerr << "usage: compile_with_test_kernels MODEL.etair OUT NAME [--profile]\n";
    return 1;
  }
  try {
    auto g = parseGraphFile(argv[1]);
    verifyOrThrow(*g);
    codegen::CompileOptions o;
    o.name = argv[3];
    o.source = argv[1];
    o.kernels = testKernel;
    o.profile = argc == 5;
    codegen::CompileSummary s = codegen::compileModel(*g, argv[2], o);
    std::cerr << s.kernels << " kernels, " << s.kernelCalls << " kernel calls, " << s.fallbackCalls
              << " fallback calls\n";
    return 0;
  } catch (const std::exception &e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  }
}
