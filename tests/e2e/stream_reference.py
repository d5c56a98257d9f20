#!/usr/bin/env python3
"""Checks a streaming run tick by tick against PyTorch on the same window.

usage: stream_reference.py (--config NAME | --variant NAME) --text-ids FILE --ticks DIR
                           --got DIR [--ilsa SPEC] [--tol 1e-4]

DIR holds one tick's images per .npy ([1, 1, C, 3, H, W], in name order); GOT/tick_NNN
holds etac's outputs for tick NNN. The window of tick t is frames t-F+1 .. t (oldest
first); before F frames have arrived, the first frame stands in for the missing ones. Built
here from the tick files alone (not from etac's ring buffer), the window is run through the
PyTorch model (weights seed 0, as export.py) and each output compared: the trajectory
within --tol of the reference's scale, ILSA's kept indices identical. Exit 1 on any miss.
"""
import argparse
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "models"))
import variants  # noqa: E402
from eta_vla import CONFIGS, IlsaSpec, build_model  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    which = ap.add_mutually_exclusive_group(required=True)
    which.add_argument("--config")
    which.add_argument("--variant")
    ap.add_argument("--text-ids", required=True)
    ap.add_argument("--ticks", required=True)
    ap.add_argument("--got", required=True)
    ap.add_argument("--ilsa", action="append", default=[])
    ap.add_argument("--tol", type=float, default=1e-4)
    a = ap.parse_args()
    torch.manual_seed(0)
    if a.config:
        model, frames = build_model(CONFIGS[a.config], 0), CONFIGS[a.config].frames
    else:
        module = variants.load(a.variant)
        model, frames = module.build(0), module.INFO.frames
    specs = [IlsaSpec.parse(s) for s in a.ilsa]
    text_ids = torch.from_numpy(np.load(a.text_ids))
    ticks = sorted(f for f in os.listdir(a.ticks) if f.endswith(".npy"))
    seen = [torch.from_numpy(np.load(os.path.join(a.ticks, f))) for f in ticks]
    worst, ok = 0.0, True
    for t in range(len(seen)):
        window = torch.cat([seen[max(0, t - (frames - 1) + j)] for j in range(frames)], dim=1)
        with torch.enable_grad():  # the variants' exports and references are in grad mode
            if specs:
                traj, kept = model.forward_ilsa(window, text_ids, specs)
            else:
                traj, kept = model(window, text_ids), {}
        if isinstance(traj, tuple):
            traj = traj[0]
        ref = traj.detach().numpy()
        got_dir = os.path.join(a.got, f"tick_{t:03d}")
        got = np.load(os.path.join(got_dir, "trajectory.npy"))
        err = float(np.abs(got - ref).max() / np.abs(ref).max())
        worst = max(worst, err)
        if not err <= a.tol:
            print(f"tick {t}: trajectory differs from PyTorch on its window by {err:.3e}")
            ok = False
        for layer, idx in kept.items():
            if not np.array_equal(np.load(os.path.join(got_dir, f"ilsa_kept_layer{layer}.npy")), idx.numpy()):
                print(f"tick {t}: ILSA layer {layer} kept other positions than PyTorch")
                ok = False
    print(f"{len(seen)} ticks: every step's trajectory within {worst:.3e} of PyTorch on its window"
          + (", ILSA kept indices identical" if specs and ok else ""))
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
