// The kernels whose results depend on indices read from the data or on the
// order of values (TopK, MaxPool's Indices, GatherND, the scatters), on the
// cases the ONNX node tests do not cover: ties and NaN, column-major indices,
// duplicate and negative indices, against the evaluator on every result; an
// index out of range fails the kernel instead of reading or writing out of
// bounds; what a kernel does not handle is refused with the reason.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "HalideView.h"
#include "OpTestUtil.h"
#include "etac/codegen/Kernel.h"

namespace etac::test {
namespace {

struct Operand1 {
  Tensor value;
  bool constant = false;
};

struct Built {
  Graph g;
  Op *op = nullptr;
  std::vector<const Tensor *> args;
};

std::unique_ptr<Built> build(const std::string &kind, const std::vector<Operand1> &ins, Attrs attrs,
                             size_t results) {
  auto b = std::make_unique<Built>();
  std::vector<Value *> vs;
  for (const Operand1 &in : ins) {
    if (in.constant)
      vs.push_back(b->g.addOp("Constant", {}, {{"value", in.value}}, {{"c", in.value.type()}})->output());
    else
      vs.push_back(b->g.addInput("x" + std::to_string(vs.size()), in.value.type()));
    b->args.push_back(&in.value);
  }
  std::vector<std::pair<std::string, TensorType>> outs(results, {"r", TensorType::unranked(DType::F32)});
  b->op = b->g.addOp(kind, vs, std::move(attrs), outs);
  std::vector<TensorType> types = inferOpTypes(*b->op);
  for (size_t i = 0; i < results; ++i) b->op->output(i)->type = types.at(i);
  return b;
}

// Runs the kernel of the op on its operands; every result.
std::vector<Tensor> runKernel(Built &b, const std::vector<Tensor> &shapes) {
  codegen::KernelOptions opts;
  opts.target = Halide::get_jit_target_from_environment();
  std::optional<codegen::HalideKernel> k = codegen::makeKernel(*b.op, opts);
  if (!k) throw Error("no kernel for " + b.op->kind);
  size_t p = 0;
  for (const Tensor *t : b.args) k->params.at(p++).set(view(const_cast<Tensor &>(*t)));
  std::vector<Tensor> outs;
  for (const Tensor &s : shapes) outs.emplace_back(s.dtype(), s.shape());
  std::vector<Halide::Buffer<>> obs;
  for (Tensor &o : outs) obs.push_back(view(o));
  Halide::Realization rz(obs);
  k->pipeline.realize(rz, opts.target);
  return outs;
}

// Every result of the kernel equals the evaluator's (NaN where it has NaN).
void check(const std::string &kind, std::vector<Operand1> ins, Attrs attrs, size_t results = 1) {
  std::unique_ptr<Built> b = build(kind, ins, attrs, results);
  std::vector<Tensor> ref = evaluateOp(*b->op, b->args);
  std::vector<Tensor> got = runKernel(*b, ref);
  ASSERT_EQ(got.size(), ref.size());
  for (size_t r = 0; r < ref.size(); ++r)
    for (int64_t i = 0; i < ref[r].numel(); ++i) {
      double w = ref[r].getDouble(i), g = got[r].getDouble(i);
      if (std::isnan(w)) {
        EXPECT_TRUE(std::isnan(g)) << kind << " result " << r << " element " << i;
        continue;
      }
      EXPECT_NEAR(g, w, 1e-5 * (1 + std::fabs(w))) << kind << " result " << r << " element " << i;
    }
}

Operand1 in(Tensor t) {
  return {std::move(t)};
}
Operand1 constant(Tensor t) {
  return {std::move(t), true};
}
Tensor ints(Ints shape, const Ints &v) {
  return tensor<int64_t>(DType::I64, std::move(shape), v);
}

// Why the op has no kernel ("" if it has one).
std::string why(const std::string &kind, std::vector<Operand1> ins, Attrs attrs, size_t results = 1) {
  std::unique_ptr<Built> b = build(kind, ins, attrs, results);
  return codegen::whyNoKernel(*b->op, {});
}

const float kNaN = std::numeric_limits<float>::quiet_NaN();

TEST(CodegenIndexing, TopKTiesAndNaN) {
  // Equal values go to the lower index; NaN ranks above every number.
  Tensor x = f32s({2, 6}, {3, 1, 3, kNaN, 1, 2, 0, 0, -1, 5, 0, 5});
  check("TopK", {in(x), constant(i64s({4}))}, {}, 2);
  check("TopK", {in(x), constant(i64s({3}))}, {{"largest", int64_t(0)}}, 2);
  check("TopK", {in(x), constant(i64s({2}))}, {{"axis", int64_t(0)}}, 2);
  check("TopK", {in(randn({3, 5, 4}, 1)), constant(i64s({2}))}, {{"axis", int64_t(-2)}}, 2);
}

TEST(CodegenIndexing, MaxPoolIndices) {
  Tensor x = randn({2, 3, 5, 6}, 2);
  Attrs a = {{"kernel_shape", Ints{3, 2}}, {"pads", Ints{1, 0, 1, 1}}, {"strides", Ints{2, 1}}};
  check("MaxPool", {in(x)}, a, 2);
  a["storage_order"] = int64_t(1);  // column-major offsets
  check("MaxPool", {in(x)}, a, 2);
  // Equal values in a window: the first tap in row-major order.
  check("MaxPool", {in(f32s({1, 1, 2, 3}, {1, 4, 4, 4, 4, 1}))}, {{"kernel_shape", Ints{2, 2}}}, 2);
  check("MaxPool", {in(randn({1, 2, 4, 5, 6}, 3))},
        {{"kernel_shape", Ints{2, 3, 2}}, {"dilations", Ints{1, 2, 2}}, {"ceil_mode", int64_t(1)}}, 2);
  check("AveragePool", {in(randn({1, 2, 7}, 4))},
        {{"kernel_shape", Ints{3}},
         {"auto_pad", std::string("SAME_LOWER")},
         {"count_include_pad", int64_t(1)}});
}

TEST(CodegenIndexing, DuplicateAndNegativeIndices) {
  Tensor data = randn({4, 3}, 5);
  Tensor nd = ints({3, 1}, {2, -4, 2});
  Tensor upd = randn({3, 3}, 6);
  for (const char *r : {"none", "add", "mul", "max", "min"})
    check("ScatterND", {in(data), in(nd), in(upd)}, {{"reduction", std::string(r)}});
  Tensor el = ints({2, 3}, {-1, 0, 1, 3, 0, -4});
  for (const char *r : {"none", "add", "mul"})
    check("ScatterElements", {in(data), in(el), in(randn({2, 3}, 7))},
          {{"reduction", std::string(r)}, {"axis", int64_t(0)}});
  check("GatherND", {in(randn({2, 3, 4}, 8)), in(ints({2, 2, 1}, {-1, 0, 2, 1}))},
        {{"batch_dims", int64_t(1)}});
  check("GatherND", {in(randn({2, 3, 4}, 9)), in(ints({2, 3}, {1, -1, 3, 0, 0, -4}))}, {});
  check("GatherElements", {in(randn({3, 4}, 10)), in(ints({2, 4}, {-1, 0, 2, 1, 0, 0, -3, 2}))},
        {{"axis", int64_t(0)}});
}

TEST(CodegenIndexing, IndexOutOfRangeFailsTheKernel) {
  Tensor data = randn({4, 3}, 11), upd = randn({1, 3}, 12);
  struct Case {
    const char *kind;
    std::vector<Operand1> ins;
  };
  std::vector<Case> cases = {
      {"ScatterND", {in(data), in(ints({1, 1}, {4})), in(upd)}},
      {"ScatterND", {in(data), in(ints({1, 1}, {-5})), in(upd)}},
      {"ScatterElements", {in(data), in(ints({1, 3}, {0, 7, 0})), in(upd)}},
      {"GatherND", {in(data), in(ints({1, 2}, {1, 3}))}},
      {"GatherElements", {in(data), in(ints({1, 3}, {0, -5, 0}))}},
  };
  for (Case &c : cases) {
    std::unique_ptr<Built> b = build(c.kind, c.ins, {}, 1);
    Ints shape;
    for (const Dim &d : b->op->output()->type.dims) shape.push_back(d.value());
    std::vector<Tensor> shapes = {Tensor(DType::F32, shape)};
    try {
      runKernel(*b, shapes);
      ADD_FAILURE() << c.kind << ": an out-of-range index did not fail the kernel";
    } catch (const Halide::RuntimeError &e) {
      EXPECT_TRUE(mentions(e.what(), c.kind)) << e.what();
      EXPECT_TRUE(mentions(e.what(), "out of range")) << e.what();
    }
  }
}

TEST(CodegenIndexing, UnsupportedInstancesAreRefusedWithTheReason) {
  // Indices wider than the data off the axis would address outside it.
  EXPECT_TRUE(mentions(
      why("GatherElements", {in(randn({2, 3}, 1)), in(ints({2, 4}, Ints(8, 0)))}, {{"axis", int64_t(0)}}),
      "do not provably fit"));
  EXPECT_TRUE(mentions(
      why("ScatterElements", {in(randn({2, 3}, 1)), in(ints({3, 2}, Ints(6, 0))), in(randn({3, 2}, 2))},
          {{"axis", int64_t(1)}}),
      "do not provably fit"));
  // auto_pad SAME_* splits the pads by the input size, unknown when symbolic.
  Graph g;
  Value *x = g.addInput("x", f32({1, 1, sym("h"), 8}));
  Op *op = g.addOp("MaxPool", {x}, {{"kernel_shape", Ints{2, 2}}, {"auto_pad", std::string("SAME_UPPER")}},
                   {{"r", TensorType::unranked(DType::F32)}});
  op->output()->type = inferOpTypes(*op).at(0);
  EXPECT_TRUE(mentions(codegen::whyNoKernel(*op, {}), "needs static spatial dims"));
}

}  // namespace
}  // namespace etac::test
