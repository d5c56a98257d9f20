#!/usr/bin/python3
"""Turns bench/run.sh's measurements into results.md and latency_vs_prune.png.

usage: report.py RESULTS.tsv --out DIR --layer L --title TEXT [--versions NAME=V ...]

RESULTS.tsv: one line per measurement, "runtime<TAB>prune<TAB>median_ms<TAB>peak_rss_mib";
prune 0 is the dense model. Ratios are speedups: other / etac (or ONNX Runtime
dense / this), so > 1 means the first named is faster. Prints results.md.
"""
import argparse
import os
import sys

ORT, TORCH, ETAC = "ONNX Runtime", "PyTorch eager", "etac"


def config_name(prune, layer):
    return "dense" if prune == 0 else f"--ilsa layer={layer},prune={prune:g}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("tsv")
    ap.add_argument("--out", required=True)
    ap.add_argument("--layer", type=int, required=True)
    ap.add_argument("--title", required=True)
    ap.add_argument("--versions", nargs="*", default=[])
    a = ap.parse_args()
    versions = dict(v.split("=", 1) for v in a.versions)

    ms, rss = {}, {}  # (runtime, prune) -> value
    with open(a.tsv) as f:
        for line in f:
            runtime, prune, median, mem = line.rstrip("\n").split("\t")
            key = (runtime, float(prune))
            ms[key], rss[key] = float(median), int(mem)
    if (ORT, 0.0) not in ms:
        sys.exit("report.py: no ONNX Runtime measurement in " + a.tsv)
    ort = ms[(ORT, 0.0)]
    prunes = sorted({p for (_, p) in ms})

    def label(runtime):
        v = versions.get(runtime, "")
        return f"{runtime} {v}" if v else runtime

    md = [a.title + ":", "", "| runtime | configuration | median ms | ONNX Runtime dense / this | peak RSS MiB |",
          "|---|---|---:|---:|---:|"]
    for runtime in (ORT, TORCH, ETAC):
        for p in prunes:
            if (runtime, p) in ms:
                t = ms[(runtime, p)]
                md.append(f"| {label(runtime)} | {config_name(p, a.layer)} | {t:.1f} | {ort / t:.2f}x "
                          f"| {rss[(runtime, p)]} |")
    md += ["", "Pair by pair (speedup of etac: the other's median / etac's; peak RSS of etac / the other's):", "",
           "| etac | vs | speedup | RSS ratio |", "|---|---|---:|---:|"]
    for p in prunes:
        if (ETAC, p) not in ms:
            continue
        mine = config_name(p, a.layer)
        pairs = [(ORT, 0.0)] + ([(TORCH, p)] if (TORCH, p) in ms else [])
        for other in pairs:
            md.append(f"| {mine} | {other[0]} {config_name(other[1], a.layer)} | {ms[other] / ms[(ETAC, p)]:.2f}x "
                      f"| {rss[(ETAC, p)] / rss[other]:.2f} |")
    text = "\n".join(md) + "\n"
    with open(os.path.join(a.out, "results.md"), "w") as f:
        f.write(text)
    print(text, end="")

    if len(prunes) < 2:
        return  # nothing to plot against the prune rate (the smoke run)
    import matplotlib
    matplotlib.use("Agg")  # no display: write the file only
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for runtime, style in ((ETAC, "o-"), (TORCH, "s--")):
        xs = [p for p in prunes if (runtime, p) in ms]
        if xs:
            ax.plot(xs, [ms[(runtime, p)] for p in xs], style, label=label(runtime))
    ax.axhline(ort, color="gray", linestyle=":", label=f"{label(ORT)} (dense)")
    ax.set_xlabel(f"ILSA prune rate at LLM layer {a.layer} (0 = dense)")
    ax.set_ylabel("median latency (ms)")
    values = list(ms.values())
    if max(values) > 10 * min(values):
        ax.set_yscale("log")  # PyTorch eager can be 10x slower: keep etac's curve readable
    else:
        ax.set_ylim(bottom=0)
    ax.set_title(a.title, fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "latency_vs_prune.png"), dpi=120)


if __name__ == "__main__":
    main()
