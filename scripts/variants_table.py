#!/usr/bin/python3
"""The per-variant table of docs/variants.md: for tiny and each independently
written variant (models/variants/), the ONNX nodes exported, the ops etac
imports and has after the default pipeline, the attention and blocks formed,
and whether any Softmax is left outside an Attention.

  scripts/variants_table.py [--etac build/bin/etac] [--work DIR] [--text-len 24]

Exports each model into WORK (default: a temporary folder), runs `etac opt`
on it, and prints a Markdown table; the numbers in the docs are this output.
"""
import argparse
import collections
import os
import re
import subprocess
import sys
import tempfile

import onnx

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, "models"))
from variants import NAMES as VARIANTS  # noqa: E402


def count(pattern, text):
    return len(re.findall(pattern, text, re.M))


def row(etac, work, name, args, text_len):
    out = os.path.join(work, name)
    subprocess.run([sys.executable, os.path.join(REPO, "models", "export.py"), *args, "-o", out,
                    "--text-len", str(text_len)], check=True, stdout=subprocess.DEVNULL)
    model = onnx.load(os.path.join(out, "model.onnx"), load_external_data=False)
    nodes = collections.Counter(n.op_type for n in model.graph.node if n.op_type != "Constant")
    opset = next(o.version for o in model.opset_import if o.domain in ("", "ai.onnx"))
    r = subprocess.run([etac, "opt", os.path.join(out, "model.onnx"), "-o", os.path.join(out, "opt.etair"),
                        "--dim", f"text_len={text_len}"], capture_output=True, text=True)
    if r.returncode != 0:
        return f"| {name} | {opset} | {sum(nodes.values())} | {r.stderr.strip()} | | | | |"
    m = re.search(r"(\d+) ops -> (\d+) ops", r.stderr)
    before, after = (m.group(1), m.group(2)) if m else ("?", "?")
    ir = open(os.path.join(out, "opt.etair")).read()
    attn = count(r"= (ILSA)?Attention\(", ir)
    causal = count(r"= (ILSA)?Attention\([^\n]*causal = 1", ir)
    softmax = count(r"= Softmax\(", ir)
    blocks = collections.Counter(re.findall(r'block = "([a-z.]+)"', ir))
    kinds = ", ".join(f"{k} {blocks[k]}" for k in ("vit.block", "tfm", "llm.layer", "decoder.layer") if blocks[k])
    return (f"| {name} | {opset} | {sum(nodes.values())} | {before} | {after} | {attn} ({causal} causal) | "
            f"{softmax} | {kinds or 'none'} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--etac", default=os.path.join(REPO, "build", "bin", "etac"))
    ap.add_argument("--work")
    ap.add_argument("--text-len", type=int, default=24)
    a = ap.parse_args()
    work = a.work or tempfile.mkdtemp(prefix="etac-variants-")
    print(f"text_len {a.text_len}; ONNX nodes without Constant; etac ops without constants, "
          "block bodies not counted\n")
    print("| model | opset | ONNX nodes | etac ops imported | after the pipeline | Attention | "
          "Softmax left | blocks |")
    print("|---|---:|---:|---:|---:|---|---:|---|")
    print(row(a.etac, work, "tiny", ["--config", "tiny"], a.text_len))
    for v in VARIANTS:
        print(row(a.etac, work, v, ["--variant", v], a.text_len))


if __name__ == "__main__":
    main()
