#!/usr/bin/env python3
"""The paper's efficiency table (ETA-VLA Table III) next to `etac analyze`.

usage: bench/flops_table.py ETAC MODEL.onnx [--text-len 64]

Runs `etac analyze --json` on MODEL (graph-only is fine: no weight is read) for dense
and the paper's ILSA configurations, and prints a Markdown table: etac's GMACs (the
matrix-product multiply-adds, the convention of the paper's "GFLOPs"), the reduction vs
dense, the same for the LLM layers alone, and the paper's figures.
"""
import argparse
import json
import subprocess
import sys

PAPER = [  # (configuration, paper GFLOPs)
    ("dense", 9105),
    ("layer=2,prune=0.35", 6091),
    ("layer=2,prune=0.6", 4773),
    ("layer=2,prune=0.85", 3556),
    ("layer=4,prune=0.35", 6190),
    ("layer=4,prune=0.6", 4963),
    ("layer=4,prune=0.85", 3830),
    ("layer=2,prune=0.35; layer=4,prune=0.6", 5447),
    ("layer=2,prune=0.6; layer=4,prune=0.85", 4068),
]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("etac")
    ap.add_argument("model")
    ap.add_argument("--text-len", type=int, default=64)
    a = ap.parse_args()
    cmd = [a.etac, "analyze", a.model, "--dim", f"text_len={a.text_len}", "--json"]
    for name, _ in PAPER[1:]:
        cmd += ["--sweep", name.replace("; ", ";")]
    report = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    configs = {c["name"]: c for c in report["configs"]}
    dense = configs["dense"]

    def llm(c):
        return sum(v["macs"] for k, v in c["by_block"].items() if k.startswith("llm.layer"))

    print(f"`etac analyze` of {a.model} at text_len={a.text_len}; GMACs = multiply-adds of the matrix products "
          f"(etac's GFLOPs are twice these, plus element-wise work).\n")
    print("| ILSA | etac GMACs | vs dense | LLM layers GMACs | LLM vs dense | paper GFLOPs | paper vs dense |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, paper in PAPER:
        c = configs[name]
        print(f"| {name} | {c['macs'] / 1e9:,.0f} | {100 * c['macs'] / dense['macs']:.1f} % "
              f"| {llm(c) / 1e9:,.0f} | {100 * llm(c) / llm(dense):.1f} % "
              f"| {paper:,} | {100 * paper / PAPER[0][1]:.1f} % |")
    seq = {name: configs[name]["seq_len_after_layer"] for name, _ in PAPER}
    print(f"\nSequence length after each LLM layer: dense {seq['dense'][0]}; "
          f"layer=4,prune=0.35: {seq['layer=4,prune=0.35'][3]} from layer 4 on; "
          f"layer=4,prune=0.85: {seq['layer=4,prune=0.85'][3]}.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
