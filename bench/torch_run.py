#!/usr/bin/env python3
"""PyTorch eager on the ETA-VLA reference model, for the benchmark.

usage: torch_run.py --config bench --inputs DIR/inputs [--seed 0] [--threads K] [--repeat N]
                    [--warmup W] [--ilsa SPEC ...] [--output-dir DIR]

Builds the model with the export's weights (same config and seed as models/export.py),
runs it on the exported inputs under torch.inference_mode() with K intra-op threads (W
untimed warm-ups, then N timed runs), and prints `median_ms` (np.median: the mean of the two
middle values for an even N), `min_ms` and `peak_rss_mb`. --output-dir DIR: the trajectory,
and with --ilsa each layer's kept indices (ilsa_kept_layer<L>.npy), as etac names them. Install libopenblas0-pthread first (Debian's
torch otherwise uses the reference BLAS).
"""
import argparse
import os
import resource
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "models"))
from eta_vla import CONFIGS, IlsaSpec, build_model  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="bench", choices=sorted(CONFIGS))
    ap.add_argument("--inputs", required=True, help="the export's inputs/ folder")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=os.cpu_count())
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--ilsa", action="append", default=[])
    ap.add_argument("--output-dir")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    model = build_model(CONFIGS[a.config], a.seed)
    images = torch.from_numpy(np.load(os.path.join(a.inputs, "images.npy")))
    text_ids = torch.from_numpy(np.load(os.path.join(a.inputs, "text_ids.npy")))
    specs = [IlsaSpec.parse(s) for s in a.ilsa]

    def run():
        if specs:
            return model.forward_ilsa(images, text_ids, specs)
        return model(images, text_ids), {}

    with torch.inference_mode():
        for _ in range(a.warmup):
            out, kept = run()
        times = []
        for _ in range(a.repeat):
            t0 = time.perf_counter()
            out, kept = run()
            times.append((time.perf_counter() - t0) * 1e3)
    if a.output_dir:
        os.makedirs(a.output_dir, exist_ok=True)
        np.save(os.path.join(a.output_dir, "trajectory.npy"), out.numpy())
        for layer, idx in sorted(kept.items()):
            np.save(os.path.join(a.output_dir, f"ilsa_kept_layer{layer}.npy"), np.asarray(idx))
    print(f"torch_version: {torch.__version__}")
    print(f"threads: {a.threads}")
    print(f"median_ms: {float(np.median(times)):.3f}")
    print(f"min_ms: {min(times):.3f}")
    print(f"peak_rss_mb: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.1f}")


if __name__ == "__main__":
    main()
