"""Writes small ONNX models, good and hostile, for the frontend's lit tests.

usage: make_models.py OUTDIR
"""
import os
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

out = sys.argv[1]
os.makedirs(out, exist_ok=True)


def save(model, name):
    onnx.save(model, os.path.join(out, name))


def model(nodes, inputs, outputs, inits=(), opset=17):
    g = helper.make_graph(nodes, "g", inputs, outputs, initializer=list(inits))
    return helper.make_model(g, opset_imports=[helper.make_opsetid("", opset)])


X = helper.make_tensor_value_info("x", TensorProto.FLOAT, [2, "n"])
Y = helper.make_tensor_value_info("y", TensorProto.FLOAT, None)

# A valid model with a symbolic dim.
save(model([helper.make_node("Add", ["x", "w"], ["y"], name="add0")], [X], [Y],
           [numpy_helper.from_array(np.ones((2, 1), np.float32), "w")]), "add.onnx")

# Two unsupported op types, used by three nodes.
save(model([helper.make_node("StringNormalizer", ["x"], ["a"], name="sn0"),
            helper.make_node("Det", ["a"], ["b"], name="det0"),
            helper.make_node("Det", ["b"], ["y"], name="det1")], [X], [Y]), "unsupported.onnx")

# Truncated: the first half of a valid model's bytes.
data = open(os.path.join(out, "add.onnx"), "rb").read()
open(os.path.join(out, "truncated.onnx"), "wb").write(data[: len(data) // 2])
open(os.path.join(out, "garbage.onnx"), "wb").write(b"\xff\xfe not a protobuf at all \x00\x01")

# External data whose location escapes the model folder.
w = numpy_helper.from_array(np.ones((2, 1), np.float32), "w")
w.data_location = TensorProto.EXTERNAL
w.ClearField("raw_data")
for key, value in [("location", "../outside.bin"), ("offset", "0"), ("length", "8")]:
    entry = w.external_data.add()
    entry.key, entry.value = key, value
open(os.path.join(out, "..", "outside.bin"), "wb").write(b"\0" * 8)
save(model([helper.make_node("Add", ["x", "w"], ["y"], name="add0")], [X], [Y], [w]), "escape.onnx")

# Same with an absolute path, and with a symlink pointing out of the folder.
w.external_data[0].value = os.path.abspath(os.path.join(out, "..", "outside.bin"))
save(model([helper.make_node("Add", ["x", "w"], ["y"], name="add0")], [X], [Y], [w]), "absolute.onnx")
link = os.path.join(out, "link.bin")
if os.path.lexists(link):
    os.remove(link)
os.symlink(os.path.abspath(os.path.join(out, "..", "outside.bin")), link)
w.external_data[0].value = "link.bin"
save(model([helper.make_node("Add", ["x", "w"], ["y"], name="add0")], [X], [Y], [w]), "symlink.onnx")

# In-folder external data, but offset + length beyond the end of the file.
open(os.path.join(out, "short.bin"), "wb").write(b"\0" * 4)
w.external_data[0].value = "short.bin"
save(model([helper.make_node("Add", ["x", "w"], ["y"], name="add0")], [X], [Y], [w]), "beyond.onnx")

# An initializer whose raw data is shorter than its shape.
bad = numpy_helper.from_array(np.ones((2, 1), np.float32), "w")
bad.raw_data = bad.raw_data[:4]
save(model([helper.make_node("Add", ["x", "w"], ["y"], name="add0")], [X], [Y], [bad]), "short_raw.onnx")

# Opset newer than supported.
save(model([helper.make_node("Neg", ["x"], ["y"], name="neg0")], [X], [Y], opset=19), "opset19.onnx")

# A node input nothing produces; a cycle.
save(model([helper.make_node("Neg", ["nowhere"], ["y"], name="neg0")], [X], [Y]), "dangling.onnx")
save(model([helper.make_node("Add", ["x", "b"], ["a"], name="n0"),
            helper.make_node("Neg", ["a"], ["b"], name="n1"),
            helper.make_node("Neg", ["a"], ["y"], name="n2")], [X], [Y]), "cycle.onnx")


# ---- More hostile models (tests/lit/frontend/hostile.test) ----

def save_add(inits, name, inputs=None, opset=17):
    """y = x + w with the given initializers (w among them)."""
    save(model([helper.make_node("Add", ["x", "w"], ["y"], name="add0")], inputs or [X], [Y], inits, opset),
         name)


def external(name, **entries):
    """Initializer w (f32[2,1]) whose data is external, with these entries."""
    t = numpy_helper.from_array(np.ones((2, 1), np.float32), name)
    t.data_location = TensorProto.EXTERNAL
    t.ClearField("raw_data")
    for key, value in entries.items():
        e = t.external_data.add()
        e.key, e.value = key, value
    return t


def raw_init(name, dims, raw, dtype=TensorProto.FLOAT):
    t = TensorProto()
    t.name, t.data_type = name, dtype
    t.dims.extend(dims)
    t.raw_data = raw
    return t


# Raw data longer than the shape; a shape with a zero dim but data.
long_raw = numpy_helper.from_array(np.ones((2, 1), np.float32), "w")
long_raw.raw_data = long_raw.raw_data + b"\0\0\0\0"
save_add([long_raw], "long_raw.onnx")
save_add([raw_init("w", [0, 1], b"\0" * 4)], "zero_dim_raw.onnx")
# Negative dim; element count beyond int64 (2^32 * 2^32); bytes beyond what
# can be stored (2^41 floats); a plausible-looking 2^36-float shape whose
# file holds 8 bytes (must be refused before 256 GiB are allocated), raw and
# as float_data.
save_add([raw_init("w", [-1, 1], b"")], "negative_dim.onnx")
save_add([raw_init("w", [2**32, 2**32], b"")], "numel_overflow.onnx")
save_add([raw_init("w", [2**21, 2**20], b"")], "too_big.onnx")
save_add([raw_init("w", [2**36], b"\0" * 8)], "huge_raw.onnx")
huge_typed = TensorProto()
huge_typed.name, huge_typed.data_type = "w", TensorProto.FLOAT
huge_typed.dims.extend([2**36])
huge_typed.float_data.extend([1.0, 2.0])
save_add([huge_typed], "huge_typed.onnx")
# An unsupported element type.
strings = TensorProto()
strings.name, strings.data_type = "w", TensorProto.STRING
strings.dims.extend([1])
strings.string_data.append(b"a")
save_add([strings], "string_init.onnx")

# Graph inputs: a negative dim; dims whose product overflows int64 (refused at
# the input, before Flatten multiplies them); not a tensor.
save(model([helper.make_node("Neg", ["x"], ["y"], name="neg0")],
           [helper.make_tensor_value_info("x", TensorProto.FLOAT, [2, -3])], [Y]), "negative_input_dim.onnx")
save(model([helper.make_node("Flatten", ["x"], ["y"], name="flat0", axis=0)],
           [helper.make_tensor_value_info("x", TensorProto.FLOAT, [2**62, 4])], [Y]), "dim_overflow.onnx")
seq = helper.make_tensor_sequence_value_info("x", TensorProto.FLOAT, [2])
save(model([helper.make_node("Neg", ["x"], ["y"], name="neg0")], [seq], [Y]), "sequence_input.onnx")

# Duplicate names: two nodes produce 'a'; two initializers 'w'; a node
# output named like a graph input; an initializer and a graph input 'w' of
# different types.
save(model([helper.make_node("Neg", ["x"], ["a"], name="n0"),
            helper.make_node("Abs", ["x"], ["a"], name="n1"),
            helper.make_node("Neg", ["a"], ["y"], name="n2")], [X], [Y]), "two_producers.onnx")
w = numpy_helper.from_array(np.ones((2, 1), np.float32), "w")
save_add([w, w], "init_twice.onnx")
save(model([helper.make_node("Neg", ["x"], ["x"], name="n0"),
            helper.make_node("Neg", ["x"], ["y"], name="n1")], [X], [Y]), "redefines_input.onnx")
save_add([w], "input_init_clash.onnx",
         inputs=[X, helper.make_tensor_value_info("w", TensorProto.FLOAT, [3])])

# Element type mismatches: Add of f32 and i64; MatMul of f32 and f16.
save_add([numpy_helper.from_array(np.ones((2, 1), np.int64), "w")], "add_f32_i64.onnx")
save(model([helper.make_node("MatMul", ["x", "m"], ["y"], name="mm0")], [X], [Y],
           [numpy_helper.from_array(np.ones((3, 2), np.float16), "m")]), "matmul_f32_f16.onnx")
# Wrong number of inputs.
save(model([helper.make_node("Add", ["x"], ["y"], name="add0")], [X], [Y]), "add_one_input.onnx")

# Opsets: beyond int32 (must not wrap to 17); no opset import at all.
save(model([helper.make_node("Neg", ["x"], ["y"], name="neg0")], [X], [Y], opset=2**32 + 17), "opset_wrap.onnx")
m = model([helper.make_node("Neg", ["x"], ["y"], name="neg0")], [X], [Y])
del m.opset_import[:]
save(m, "no_opset.onnx")

# Graph structure: no nodes and no outputs; an output nothing produces; an
# empty file; a model without a graph.
save(model([], [X], []), "empty_graph.onnx")
save(model([helper.make_node("Neg", ["x"], ["y"], name="neg0")], [X],
           [Y, helper.make_tensor_value_info("z", TensorProto.FLOAT, None)]), "unproduced_output.onnx")
open(os.path.join(out, "empty.onnx"), "wb").close()
save(onnx.ModelProto(ir_version=8), "no_graph.onnx")

# Attributes: Concat without its required axis; Transpose perm as floats;
# Conv kernel_shape of the wrong length; Softmax axis out of range; an
# attribute given twice; Cast to an unsupported type; a Constant with two
# values.
save(model([helper.make_node("Concat", ["x", "x"], ["y"], name="cat0")], [X], [Y]), "concat_no_axis.onnx")
perm = helper.make_attribute("perm", [1.0, 0.0])
tr = helper.make_node("Transpose", ["x"], ["y"], name="tr0")
tr.attribute.append(perm)
save(model([tr], [X], [Y]), "perm_floats.onnx")
img = helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 1, 4, 4])
save(model([helper.make_node("Conv", ["x", "k"], ["y"], name="conv0", kernel_shape=[3])], [img], [Y],
           [numpy_helper.from_array(np.ones((1, 1, 3, 3), np.float32), "k")]), "conv_kernel_shape.onnx")
save(model([helper.make_node("Softmax", ["x"], ["y"], name="sm0", axis=5)], [X], [Y]), "softmax_axis.onnx")
twice = helper.make_node("Softmax", ["x"], ["y"], name="sm0", axis=1)
twice.attribute.append(helper.make_attribute("axis", 0))
save(model([twice], [X], [Y]), "attr_twice.onnx")
save(model([helper.make_node("Cast", ["x"], ["y"], name="cast0", to=TensorProto.STRING)], [X], [Y]),
     "cast_string.onnx")
c = helper.make_node("Constant", [], ["c"], name="c0", value_float=1.0)
c.attribute.append(helper.make_attribute("value_int", 1))
save(model([c, helper.make_node("Add", ["x", "c"], ["y"], name="add0")], [X], [Y]), "constant_two_values.onnx")

# External data: a hard link inside the folder; a non-numeric and a negative
# offset; a location that is a directory; a length that contradicts the
# shape; no location; a location that does not exist.
open(os.path.join(out, "data.bin"), "wb").write(b"\0" * 8)
hard = os.path.join(out, "hard.bin")
if os.path.lexists(hard):
    os.remove(hard)
os.link(os.path.join(out, "data.bin"), hard)
open(os.path.join(out, "ok.bin"), "wb").write(b"\0" * 16)
save_add([external("w", location="hard.bin")], "hardlink.onnx")
save_add([external("w", location="ok.bin", offset="abc")], "offset_nan.onnx")
save_add([external("w", location="ok.bin", offset="-4")], "offset_negative.onnx")
save_add([external("w", location="ok.bin", offset="99999999999999999999")], "offset_huge.onnx")
save_add([external("w", location="ok.bin", offset="12")], "offset_beyond.onnx")
os.makedirs(os.path.join(out, "adir"), exist_ok=True)
save_add([external("w", location="adir")], "location_dir.onnx")
save_add([external("w", location="ok.bin", length="4")], "length_mismatch.onnx")
save_add([external("w", offset="0")], "no_location.onnx")
save_add([external("w", location="missing.bin")], "location_missing.onnx")
# Offsets that are not a multiple of the element size are fine (copied).
save_add([external("w", location="ok.bin", offset="1")], "offset_unaligned.onnx")

# Found by fuzzing: models below opset 13 go through ONNX's version
# converter, which crashed (SEGV) on an output nothing produces or an input
# nothing defines; etac now checks the structure first.
save(model([], [X], [Y], opset=7), "old_opset_unproduced.onnx")
save(model([helper.make_node("Neg", ["nowhere"], ["y"], name="neg0")], [X], [Y], opset=7),
     "old_opset_dangling.onnx")
save(model([helper.make_node("Add", ["x", "b"], ["a"], name="n0"),
            helper.make_node("Neg", ["a"], ["b"], name="n1"),
            helper.make_node("Neg", ["a"], ["y"], name="n2")], [X], [Y], opset=7), "old_opset_cycle.onnx")

# Old-opset models that break their op's schema: ONNX's version converter
# trusts the schema (a 98-byte opset-1 Softmax with no input crashed it in
# Softmax_12_13::adapt), so etac checks every node against ONNX's schema of
# the model's opset first. Wrong input counts (too few, too many, a required
# input left empty), wrong output counts, a wrong attribute kind, an unknown
# or missing required attribute, an op the opset does not have.
def old(nodes, name, opset, inputs=None):
    save(model(nodes, inputs or [X], [Y], opset=opset), name)


old([helper.make_node("Softmax", [], ["y"], name="sm0")], "old_softmax_no_input.onnx", 1)
old([helper.make_node("Add", ["x", "x", "x"], ["y"], name="add0")], "old_add_three_inputs.onnx", 7)
old([helper.make_node("Conv", ["x"], ["y"], name="conv0")], "old_conv_one_input.onnx", 11)
old([helper.make_node("Clip", ["", "x"], ["y"], name="clip0")], "old_clip_empty_input.onnx", 12)
old([helper.make_node("Relu", ["x"], ["y", "z"], name="relu0")], "old_relu_two_outputs.onnx", 6)
old([helper.make_node("Dropout", ["x"], ["y", "m", "z"], name="drop0")], "old_dropout_three_outputs.onnx", 10)
old([helper.make_node("Split", ["x"], ["y", "z"], name="split0", split=[1.0, 1.0])],
    "old_split_float_attr.onnx", 2)
old([helper.make_node("Softmax", ["x"], ["y"], name="sm0", axes=[1])], "old_softmax_unknown_attr.onnx", 11)
old([helper.make_node("Concat", ["x", "x"], ["y"], name="cat0")], "old_concat_no_axis.onnx", 4)
old([helper.make_node("Trilu", ["x"], ["y"], name="tri0")], "old_trilu_opset12.onnx", 12)
old([helper.make_node("Unsqueeze", ["x", "x"], ["y"], name="unsq0", axes=[0])], "old_unsqueeze_two_inputs.onnx", 11)
old([helper.make_node("Reshape", ["x"], ["y"], name="rs0")], "old_reshape_one_input.onnx", 5)

# Found by fuzzing: ONNX's Gemm 6 -> 7 adapter indexes the recorded shapes
# of A and B as matrices and reads C's, so an opset-6 Gemm whose A has no
# recorded shape, or whose B is rank 1, crashed it; one with shapes converts.
GW = [numpy_helper.from_array(np.arange(12, dtype=np.float32).reshape(3, 4), "w"),
      numpy_helper.from_array(np.ones(4, np.float32), "c")]
X23 = helper.make_tensor_value_info("x", TensorProto.FLOAT, [2, 3])
save(model([helper.make_node("Neg", ["x"], ["a"], name="neg0"),
            helper.make_node("Gemm", ["a", "w", "c"], ["y"], name="gemm0", broadcast=1)], [X23], [Y], GW, 6),
     "old_gemm_no_shape.onnx")
save(model([helper.make_node("Gemm", ["x", "v", "c"], ["y"], name="gemm0", broadcast=1)], [X23], [Y],
           [numpy_helper.from_array(np.ones(3, np.float32), "v"), GW[1]], 6), "old_gemm_rank1.onnx")
save(model([helper.make_node("Gemm", ["x", "w", "c"], ["y"], name="gemm0", broadcast=1)], [X23], [Y], GW, 6),
     "old_gemm_ok.onnx")

# Values whose size cannot exist: a graph input of 2^120 elements (compiled
# with exit 0 and a 0 KiB arena before); one of 2^62 f32 (2^64 bytes); a
# node result of 2^40 * 2^40 * 2^40 elements from a small input (Expand
# to a constant shape); a symbolic dim does not hide a constant overflow.
save(model([helper.make_node("Neg", ["x"], ["y"], name="neg0")],
           [helper.make_tensor_value_info("x", TensorProto.FLOAT, [2**40, 2**40, 2**40])], [Y]),
     "input_numel_overflow.onnx")
save(model([helper.make_node("Neg", ["x"], ["y"], name="neg0")],
           [helper.make_tensor_value_info("x", TensorProto.FLOAT, ["n", 2**31, 2**31])], [Y]),
     "input_bytes_overflow.onnx")
save(model([helper.make_node("Expand", ["x", "s"], ["y"], name="expand0")],
           [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])], [Y],
           [numpy_helper.from_array(np.array([2**40, 2**40, 2**40], np.int64), "s")]),
     "result_numel_overflow.onnx")

# If: one whose condition is a graph input cannot be resolved at import;
# an If whose branch uses an op etac lacks; a branch with the wrong number
# of outputs.
def branch(name, nodes, outs):
    return helper.make_graph(nodes, name, [], [helper.make_tensor_value_info(o, TensorProto.FLOAT, None)
                                               for o in outs])


C = helper.make_tensor_value_info("c", TensorProto.BOOL, [])
then_neg = branch("then", [helper.make_node("Neg", ["x"], ["t"], name="neg_t")], ["t"])
else_abs = branch("else", [helper.make_node("Abs", ["x"], ["e"], name="abs_e")], ["e"])
save(model([helper.make_node("If", ["c"], ["y"], name="if0", then_branch=then_neg, else_branch=else_abs)],
           [X, C], [Y]), "if_dynamic.onnx")
true = numpy_helper.from_array(np.array(True), "cond")
save(model([helper.make_node("If", ["cond"], ["y"], name="if0", then_branch=branch(
    "then", [helper.make_node("Det", ["x"], ["t"], name="det_t")], ["t"]), else_branch=else_abs)],
    [X], [Y], [true]), "if_branch_unsupported.onnx")
save(model([helper.make_node("If", ["cond"], ["y"], name="if0", then_branch=branch(
    "then", [helper.make_node("Neg", ["x"], ["t"], name="neg_t"),
             helper.make_node("Abs", ["x"], ["u"], name="abs_u")], ["t", "u"]), else_branch=else_abs)],
    [X], [Y], [true]), "if_branch_outputs.onnx")
# A constant condition: the else branch is taken (inlined), through a
# branch that uses an outer value and has an initializer of its own.
false = numpy_helper.from_array(np.array(False), "cond")
else_init = helper.make_graph([helper.make_node("Mul", ["x", "two"], ["e"], name="mul_e")], "else", [],
                              [helper.make_tensor_value_info("e", TensorProto.FLOAT, None)],
                              initializer=[numpy_helper.from_array(np.array(2.0, np.float32), "two")])
save(model([helper.make_node("If", ["cond"], ["y"], name="if0", then_branch=then_neg, else_branch=else_init)],
           [X], [Y], [false]), "if_constant.onnx")
# A Loop stays unsupported.
save(model([helper.make_node("Loop", ["", "cond"], ["y"], name="loop0", body=then_neg)], [X], [Y], [true]),
     "loop.onnx")
# Einsum: an output index no operand has; a term that does not match the
# operand's rank.
save(model([helper.make_node("Einsum", ["x"], ["y"], name="ein0", equation="ij->k")], [X], [Y]),
     "einsum_output_index.onnx")
save(model([helper.make_node("Einsum", ["x", "x"], ["y"], name="ein0", equation="ijk,jk")], [X], [Y]),
     "einsum_rank.onnx")
# Found by fuzzing (a 20 s timeout): a Reshape whose shape operand is a
# 1-D input of a billion elements typed its result with a billion unknown
# dims; a rank above 64 is an error now.
save(model([helper.make_node("Reshape", ["x", "s"], ["y"], name="reshape0")],
           [X, helper.make_tensor_value_info("s", TensorProto.INT64, [1000000000])], [Y]), "reshape_huge_rank.onnx")
# Found by fuzzing: a raw bool byte other than 0 or 1 (here '-', 45) was
# read as a C++ bool (undefined); raw bools are normalised to 0/1 (non-zero
# is true), so this If takes its then branch.
save(model([helper.make_node("If", ["cond"], ["y"], name="if0", then_branch=then_neg, else_branch=else_abs)],
           [X], [Y], [raw_init("cond", [], b"\x2d", TensorProto.BOOL)]), "if_bool_raw.onnx")
