"""Writes ONNX models that compute shapes at run time the way torch exports
do (Shape -> Gather -> Unsqueeze -> Concat -> Reshape, Range over a gathered
dim, ConstantOfShape, Expand behind Where(Equal(shape, -1)), Slice with
computed ends), for the lit test of symbolic shape values, and inputs for
them at text lengths 3 and 6 (x3.npy, ids3.npy, x6.npy, ids6.npy).

usage: make_shape_models.py OUTDIR
"""
import os
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

out = sys.argv[1]
os.makedirs(out, exist_ok=True)


def const(name, array):
    return helper.make_node("Constant", [], [name], name=name + "_node",
                            value=numpy_helper.from_array(np.asarray(array), name + "_value"))


def i64(name, values):
    return const(name, np.array(values, dtype=np.int64))


def node(op, ins, outs, **attrs):
    return helper.make_node(op, ins, outs, name=outs[0] + "_node", **attrs)


def save(nodes, inputs, outputs, name):
    g = helper.make_graph(nodes, "g", inputs,
                          [helper.make_tensor_value_info(o, t, None) for o, t in outputs])
    model = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
    onnx.save(model, os.path.join(out, name))


F, I, B = TensorProto.FLOAT, TensorProto.INT64, TensorProto.BOOL
X = helper.make_tensor_value_info("x", F, [1, "text_len", 8])
IDS = helper.make_tensor_value_info("ids", I, [1, "text_len"])

# h: [1, text_len+4, 8], four fixed tokens before the text.
prefix = [const("prefix", np.zeros((1, 4, 8), np.float32)),
          node("Concat", ["prefix", "x"], ["h"], axis=1)]
# n = h.shape[1], as torch reads it: a scalar, then cast to int64.
length = [node("Shape", ["h"], ["h_shape"]),
          i64("one", 1),
          node("Gather", ["h_shape", "one"], ["n_raw"], axis=0),
          node("Cast", ["n_raw"], ["n"], to=I),
          i64("axes0", [0]),
          node("Unsqueeze", ["n", "axes0"], ["n1"])]

save(prefix + length + [
    # RoPE positions and their table.
    i64("zero", 0),
    node("Range", ["zero", "n", "one"], ["pos"]),
    node("Cast", ["pos"], ["pos_f"], to=F),
    i64("axes1", [1]),
    node("Unsqueeze", ["pos_f", "axes1"], ["pos_col"]),
    const("inv_freq", np.ones(4, np.float32)),
    node("Mul", ["pos_col", "inv_freq"], ["angles"]),
    # The attention mask's zeros: [n, n].
    node("Concat", ["n1", "n1"], ["mask_shape"], axis=0),
    node("ConstantOfShape", ["mask_shape"], ["mask"],
         value=numpy_helper.from_array(np.zeros(1, np.float32), "mask_value")),
    # Split into heads and back.
    i64("batch", [1]),
    i64("heads", [2, 4]),
    node("Concat", ["batch", "n1", "heads"], ["heads_shape"], axis=0),
    node("Reshape", ["h", "heads_shape"], ["h_heads"]),
    i64("minus1", [-1]),
    node("Concat", ["batch", "n1", "minus1"], ["flat_shape"], axis=0),
    node("Reshape", ["h_heads", "flat_shape"], ["h_flat"]),
    # The text part: h[:, 4 : 4 + ids.shape[1]].
    node("Shape", ["ids"], ["ids_shape"]),
    node("Gather", ["ids_shape", "one"], ["t"], axis=0),
    node("Unsqueeze", ["t", "axes0"], ["t1"]),
    i64("four", [4]),
    node("Add", ["t1", "four"], ["text_end"]),
    node("Slice", ["h", "four", "text_end", "axes1"], ["text"]),
    # Expand a learned row to [1, n, 8] through torch's -1 guard.
    i64("eight", [8]),
    node("Concat", ["batch", "n1", "eight"], ["target"], axis=0),
    i64("minus1s", [-1, -1, -1]),
    node("Equal", ["target", "minus1s"], ["is_m1"]),
    i64("ones", [1, 1, 1]),
    node("Where", ["is_m1", "ones", "target"], ["target_safe"]),
    const("row", np.ones((1, 1, 8), np.float32)),
    node("Expand", ["row", "target_safe"], ["rows"]),
], [X, IDS], [("angles", F), ("mask", F), ("h_flat", F), ("text", F), ("rows", F)], "torch_shapes.onnx")

# n / 2 is not affine in text_len: the dim it sets stays unknown, and so does
# the -1 next to it.
save(prefix + length + [
    i64("two", 2),
    node("Div", ["n", "two"], ["half"]),
    node("Unsqueeze", ["half", "axes0"], ["half1"]),
    i64("batch", [1]),
    i64("minus1", [-1]),
    node("Concat", ["batch", "half1", "minus1"], ["half_shape"], axis=0),
    node("Reshape", ["h", "half_shape"], ["h_half"]),
], [X], [("h_half", F)], "inexact.onnx")

for n in (3, 6):
    np.save(os.path.join(out, f"x{n}.npy"), np.ones((1, n, 8), np.float32))
    np.save(os.path.join(out, f"ids{n}.npy"), np.zeros((1, n), np.int64))
