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
