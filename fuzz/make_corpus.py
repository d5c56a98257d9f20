"""Writes the fuzzers' seed corpora from the project's test inputs.

usage: make_corpus.py OUTDIR

OUTDIR/onnx_import_fuzzer: the frontend lit test models (good and hostile)
  and a sample of the ONNX backend node tests (libonnx-testdata);
OUTDIR/etair_parse_fuzzer: every .etair file of tests/lit;
OUTDIR/npy_read_fuzzer: small .npy arrays of every dtype etac reads, format
  versions 1-3, and a few broken ones.
Nothing here is committed as a binary: the corpora are regenerated each run.
"""
import glob
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np

repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
out = sys.argv[1]


def fresh(name):
    d = os.path.join(out, name)
    shutil.rmtree(d, ignore_errors=True)
    os.makedirs(d)
    return d


# ONNX: the lit test models, then every 8th node test (about 130 small models).
d = fresh("onnx_import_fuzzer")
with tempfile.TemporaryDirectory() as tmp:
    subprocess.run([sys.executable, os.path.join(repo, "tests/lit/frontend/Inputs/make_models.py"), tmp + "/m"],
                   check=True)
    for f in sorted(glob.glob(tmp + "/m/*.onnx")):
        shutil.copy(f, os.path.join(d, "lit-" + os.path.basename(f)))
node_tests = sorted(glob.glob("/usr/share/libonnx-testdata/data/node/*/model.onnx"))
for f in node_tests[::8]:
    shutil.copy(f, os.path.join(d, "node-" + os.path.basename(os.path.dirname(f)) + ".onnx"))
# The same node tests relabelled to old opsets (1-12): below opset 13 a model
# goes through etac's schema check and then ONNX's version converter, the
# path that crashed on wrong arities. Many of these break their op's old
# schema (an input added since, an attribute that was an input), which is
# what the fuzzer should start from. The lit models include old-opset ones
# with wrong arities by construction (make_models.py).
import onnx  # noqa: E402
for i, f in enumerate(node_tests[3::16]):
    m = onnx.load(f)
    for imp in m.opset_import:
        if imp.domain in ("", "ai.onnx"):
            imp.version = 1 + i % 12
    onnx.save(m, os.path.join(d, f"old{1 + i % 12}-" + os.path.basename(os.path.dirname(f)) + ".onnx"))

# .etair: the IR test files.
d = fresh("etair_parse_fuzzer")
for f in sorted(glob.glob(os.path.join(repo, "tests/lit/**/*.etair"), recursive=True)):
    shutil.copy(f, os.path.join(d, os.path.basename(os.path.dirname(f)) + "-" + os.path.basename(f)))

# .npy
d = fresh("npy_read_fuzzer")
arrays = {
    "f32": np.arange(6, dtype=np.float32).reshape(2, 3),
    "f64": np.array([1.5, -2.0]),
    "f16": np.ones((1, 2, 2), np.float16),
    "i64": np.array([[1, 2], [3, 4]], np.int64),
    "i32": np.array([7], np.int32),
    "i8": np.array([-1, 2], np.int8),
    "u8": np.array([255], np.uint8),
    "bool": np.array([True, False]),
    "scalar": np.float32(3.0),
    "empty": np.zeros((0, 4), np.float32),
}
for name, a in arrays.items():
    np.save(os.path.join(d, name + ".npy"), a)
    for version in [(2, 0), (3, 0)]:
        with open(os.path.join(d, f"{name}-v{version[0]}.npy"), "wb") as f:
            np.lib.format.write_array(f, np.asarray(a), version=version)
np.save(os.path.join(d, "fortran.npy"), np.asfortranarray(np.ones((2, 3), np.float32)))
good = open(os.path.join(d, "f32.npy"), "rb").read()
open(os.path.join(d, "truncated.npy"), "wb").write(good[:-5])
