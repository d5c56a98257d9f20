#!/usr/bin/python3
"""Turns bench/run.sh's measurements into results.md and latency_vs_prune.png.

usage: report.py RESULTS.tsv --out DIR --title TEXT [--bounds BOUNDS.tsv] [--baselines BASE.tsv]
                 [--checks CHECKS.txt] [--versions NAME=V ...]

RESULTS.tsv: one line per measurement, "runtime<TAB>config<TAB>median_ms<TAB>peak_rss_mib",
config "dense" or an ILSA spec "layer=L,prune=P"; several lines of one runtime and config
(bench/run.sh's rounds) give the median of their medians, written with the count of rounds to
DIR/medians.tsv. BOUNDS.tsv: "config<TAB>FLOPs bound on the
speedup over dense". BASE.tsv: "runtime<TAB>idle peak RSS MiB". Ratios are speedups: other /
this, so > 1 means the row is faster; speedups have three decimals (at two, 1.196x read as
1.20x against a 1.2x goal). Prints results.md.
"""
import argparse
import os
import sys

ORT, TORCH, ETAC = "ONNX Runtime", "PyTorch eager", "etac"
ETAC_BF16 = "etac bf16"  # etac compile --precision bf16, dense


def spec(config):
    """(layer, prune) of an ILSA config; (0, 0.0) for dense."""
    if config == "dense":
        return 0, 0.0
    kv = dict(part.split("=", 1) for part in config.split(","))
    return int(kv["layer"]), float(kv["prune"])


def median(values):
    """The middle value; for an even count the mean of the two middle ones."""
    v = sorted(values)
    n = len(v)
    return v[n // 2] if n % 2 else (v[n // 2 - 1] + v[n // 2]) / 2


def read_tsv(path, columns):
    rows = []
    if path and os.path.exists(path):
        with open(path) as f:
            for line in f:
                if line.strip():
                    fields = line.rstrip("\n").split("\t")
                    if len(fields) != columns:
                        sys.exit(f"report.py: {path}: expected {columns} fields, got {line!r}")
                    rows.append(fields)
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("tsv")
    ap.add_argument("--out", required=True)
    ap.add_argument("--title", required=True)
    ap.add_argument("--bounds")
    ap.add_argument("--baselines")
    ap.add_argument("--checks", help="bench/run.sh's checks.txt: every row's output against its reference")
    ap.add_argument("--versions", nargs="*", default=[])
    a = ap.parse_args()
    versions = dict(v.split("=", 1) for v in a.versions)

    # Several lines of one (runtime, config): bench/run.sh's rounds. The row
    # is the median of the rounds' medians, its peak RSS the largest.
    rounds = {}  # (runtime, config) -> [(median ms, peak RSS MiB)]
    for runtime, config, med, mem in read_tsv(a.tsv, 4):
        rounds.setdefault((runtime, config), []).append((float(med), int(mem)))
    ms = {key: median([m for m, _ in v]) for key, v in rounds.items()}
    rss = {key: max(r for _, r in v) for key, v in rounds.items()}
    with open(os.path.join(a.out, "medians.tsv"), "w") as f:
        for (runtime, config), v in sorted(rounds.items()):
            f.write(f"{runtime}\t{config}\t{ms[(runtime, config)]:.1f}\t{len(v)}\n")
    bounds = {c: float(b) for c, b in read_tsv(a.bounds, 2)}
    idle = {r: int(m) for r, m in read_tsv(a.baselines, 2)}
    if (ORT, "dense") not in ms:
        sys.exit("report.py: no ONNX Runtime measurement in " + a.tsv)
    ort = ms[(ORT, "dense")]
    configs = sorted({c for (_, c) in ms}, key=spec)

    def label(runtime):
        v = versions.get(runtime, "")
        return f"{runtime} {v}" if v else runtime

    def memory(runtime, config):
        base = idle.get(runtime)
        m = rss[(runtime, config)]
        return f"{m} | {base} | {m - base}" if base is not None else f"{m} | - | -"

    md = [a.title + ":", "",
          "| runtime | configuration | median ms | ONNX Runtime dense / this | peak RSS MiB | idle MiB | net MiB |",
          "|---|---|---:|---:|---:|---:|---:|"]
    for runtime in (ORT, TORCH, ETAC, ETAC_BF16):
        for c in configs:
            if (runtime, c) in ms:
                t = ms[(runtime, c)]
                md.append(f"| {label(runtime)} | {c} | {t:.1f} | {ort / t:.3f}x | {memory(runtime, c)} |")
    md += ["", "idle: the runtime's process with its library loaded and no model; net = peak - idle.", ""]
    if any(len(v) > 1 for v in rounds.values()):
        md += ["Each round's median (ms), in the order measured:", ""]
        for (runtime, config), v in sorted(rounds.items(), key=lambda kv: (kv[0][0], spec(kv[0][1]))):
            if len(v) > 1:
                md.append(f"- {runtime}, {config}: " + ", ".join(f"{m:.1f}" for m, _ in v))
        md.append("")

    if (ETAC, "dense") in ms and any(c != "dense" for c in configs):
        dense = ms[(ETAC, "dense")]
        md += ["ILSA against its FLOPs bound (`etac analyze`: dense FLOPs / the configuration's):", "",
               "| etac configuration | speedup over etac dense | FLOPs bound | measured / bound | vs ONNX Runtime dense |",
               "|---|---:|---:|---:|---:|"]
        for c in configs:
            if c == "dense" or (ETAC, c) not in ms:
                continue
            s = dense / ms[(ETAC, c)]
            b = bounds.get(c)
            bound = f"{b:.3f}x | {100 * s / b:.0f} %" if b else "- | -"
            md.append(f"| {c} | {s:.3f}x | {bound} | {ort / ms[(ETAC, c)]:.3f}x |")
        md.append("")

    md += ["Pair by pair (speedup of etac: the other's median / etac's; peak RSS of etac / the other's):", "",
           "| etac | vs | speedup | RSS ratio | net RSS ratio |", "|---|---|---:|---:|---:|"]
    for c in configs:
        if (ETAC, c) not in ms:
            continue
        for other in [(ORT, "dense")] + ([(TORCH, c)] if (TORCH, c) in ms else []):
            net = "-"
            if ETAC in idle and other[0] in idle:
                net = f"{(rss[(ETAC, c)] - idle[ETAC]) / max(1, rss[other] - idle[other[0]]):.2f}"
            md.append(f"| {c} | {other[0]} {other[1]} | {ms[other] / ms[(ETAC, c)]:.3f}x "
                      f"| {rss[(ETAC, c)] / rss[other]:.2f} | {net} |")
    if (ETAC_BF16, "dense") in ms:
        mine = (ETAC_BF16, "dense")
        net = "-"
        if ETAC_BF16 in idle and ORT in idle:
            net = f"{(rss[mine] - idle[ETAC_BF16]) / max(1, rss[(ORT, 'dense')] - idle[ORT]):.2f}"
        md.append(f"| bf16 dense | {ORT} dense (fp32) | {ort / ms[mine]:.3f}x | {rss[mine] / rss[(ORT, 'dense')]:.2f} "
                  f"| {net} |")
    if a.checks:
        with open(a.checks) as f:
            checks = f.read().rstrip("\n")
        md += ["", "Outputs checked in this run (max |got - ref| / max |ref|; kept sets must be identical):", "",
               "```", checks, "```"]
    text = "\n".join(md) + "\n"
    with open(os.path.join(a.out, "results.md"), "w") as f:
        f.write(text)
    print(text, end="")

    ilsa = [c for c in configs if c != "dense"]
    if not ilsa:
        return  # nothing to plot against the prune rate (the smoke run)
    import matplotlib
    matplotlib.use("Agg")  # no display: write the file only
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    layers = sorted({spec(c)[0] for c in ilsa})
    for runtime, style in ((ETAC, "o-"), (TORCH, "s--")):
        for layer in layers:
            cs = ["dense"] + [c for c in ilsa if spec(c)[0] == layer]
            cs = [c for c in cs if (runtime, c) in ms]
            if cs:
                ax.plot([spec(c)[1] for c in cs], [ms[(runtime, c)] for c in cs], style,
                        label=f"{label(runtime)}, ILSA at layer {layer}")
    ax.axhline(ort, color="gray", linestyle=":", label=f"{label(ORT)} (dense)")
    ax.set_xlabel("ILSA prune rate (0 = dense)")
    ax.set_ylabel("median latency (ms)")
    values = list(ms.values())
    if max(values) > 10 * min(values):
        ax.set_yscale("log")  # PyTorch eager can be 10x slower: keep etac's curve readable
    else:
        ax.set_ylim(bottom=0)
    ax.set_title(a.title, fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "latency_vs_prune.png"), dpi=120)


if __name__ == "__main__":
    main()
