"""Writes hostile .etair texts and .npy inputs for the lit tests
(hostile-etair.test, hostile-npy.test).

usage: make_files.py OUTDIR
"""
import os
import struct
import sys

import numpy as np

out = sys.argv[1]
os.makedirs(out, exist_ok=True)


def write(name, data):
    mode = "wb" if isinstance(data, bytes) else "w"
    with open(os.path.join(out, name), mode) as f:
        f.write(data)


# ---- .etair ----
GOOD = "graph @g(%x: f32[2]) {\n  %y = Neg(%x) : f32[2]\n  return %y\n}\n"
write("good.etair", GOOD)
write("syntax.etair", "graph @g(%x: f32[2] {\n  return %x\n}\n")
write("unknown_op.etair", "graph @g(%x: f32[2]) {\n  %y = Frobnicate(%x) : f32[2]\n  return %y\n}\n")
write("type_mismatch.etair",
      "graph @g(%x: f32[2], %i: i64[2]) {\n  %y = Add(%x, %i) : f32[2]\n  return %y\n}\n")
write("wrong_result_type.etair", "graph @g(%x: f32[2]) {\n  %y = Neg(%x) : f32[3]\n  return %y\n}\n")
write("undefined.etair", "graph @g(%x: f32[2]) {\n  %y = Neg(%z) : f32[2]\n  return %y\n}\n")
write("defined_twice.etair",
      "graph @g(%x: f32[2]) {\n  %y = Neg(%x) : f32[2]\n  %y = Abs(%x) : f32[2]\n  return %y\n}\n")
write("unterminated.etair", 'graph @g(%x: f32[2]) {\n  meta "etac.config = "tiny\n  return %x\n}\n')
write("unknown_dtype.etair", "graph @g(%x: f33[2]) {\n  return %x\n}\n")
# A literal claiming 10^12 elements: refused before 4 TB are allocated.
write("huge_literal.etair",
      "graph @g() {\n  %c = Constant() {value = dense<f32[1000000,1000000]: 1.0>} : f32[1000000,1000000]\n"
      "  return %c\n}\n")
write("short_literal.etair",
      "graph @g() {\n  %c = Constant() {value = dense<f32[3]: 1.0, 2.0>} : f32[3]\n  return %c\n}\n")
# Dims whose sum overflows int64.
write("dim_overflow.etair", "graph @g(%x: f32[9223372036854775807+n+1]) {\n  return %x\n}\n")
write("int_overflow.etair", "graph @g(%x: f32[99999999999999999999]) {\n  return %x\n}\n")
# Bodies nested 20000 deep: refused, not a stack overflow.
depth = 20000
nested = "graph @g(%x: f32[2]) {\n"
for i in range(depth):
    nested += "  %y = Block(%x) {block = \"b\", index = 1} : f32[2] {\n  inputs(%x: f32[2])\n"
nested += "  return %x\n" + "  }\n  return %y\n" * depth + "}\n"
write("deep.etair", nested)
write("trailing.etair", GOOD + "graph @h() {\n}\n")
write("empty.etair", "")

# ---- .npy, for `etac run --interpret` on add.onnx (x: f32[2,n]) ----
good = os.path.join(out, "x.npy")
np.save(good, np.ones((2, 3), np.float32))
data = open(good, "rb").read()
write("bad_magic.npy", b"\x93NUMPZ" + data[6:])
write("truncated.npy", data[:-4])
np.save(os.path.join(out, "wrong_dtype.npy"), np.ones((2, 3), np.int64))
np.save(os.path.join(out, "wrong_shape.npy"), np.ones((3, 2), np.float32))
np.save(os.path.join(out, "wrong_rank.npy"), np.ones((2, 3, 1), np.float32))
np.save(os.path.join(out, "fortran.npy"), np.asfortranarray(np.ones((2, 3), np.float32)))
np.save(os.path.join(out, "complex.npy"), np.ones((2, 3), np.complex64))
# A version 2 header claiming 2 GiB, in a file of a few bytes.
write("huge_header.npy", b"\x93NUMPY\x02\x00" + struct.pack("<I", 2**31) + b"{'descr': '<f4'")
# A real but oversized header (2 MiB of padding).
hdr = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }" + " " * (2 << 20) + "\n"
write("big_header.npy", b"\x93NUMPY\x02\x00" + struct.pack("<I", len(hdr)) + hdr.encode() + b"\0" * 24)
hdr = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, -3), }\n"
write("negative_shape.npy", b"\x93NUMPY\x01\x00" + struct.pack("<H", len(hdr)) + hdr.encode())
hdr = "{'descr': '<f4', 'fortran_order': False, 'shape': (4294967296, 4294967296), }\n"
write("shape_overflow.npy", b"\x93NUMPY\x01\x00" + struct.pack("<H", len(hdr)) + hdr.encode())
write("no_shape.npy", b"\x93NUMPY\x01\x00" + struct.pack("<H", 30) + b"{'descr': '<f4', 'fortran'}  \n")
write("empty.npy", b"")
# Negative leading terms, as the printer writes them.
write("negative_terms.etair", "graph @g(%x: f32[-n+2*m], %y: f32[-n+3]) {\n  return %x, %y\n}\n")
