#!/usr/bin/env python3
"""Drives the two compiled parts of a model's streaming form tick by tick and checks each
step against the compiled full model's run() on the same window.

usage: stream_drive.py --frame-run BIN --rest-run BIN --full-run BIN --ticks DIR
                       --input NAME=FILE ... --work DIR [--tol 1e-6] [--frames F]

FRAME-RUN is the runner of `etac compile --stream-part frame` (images of one tick ->
the new frame's encodings), REST-RUN of `--stream-part rest` (the other inputs and one
`<cut>.window` per encoding -> the outputs), FULL-RUN of the plain library. The ring of F
encodings is kept here: the window of tick t holds the encodings of frames t-F+1 .. t,
oldest first, the first frame standing in for frames before it; an encoding sits at the
window's frame axis (the axis where the encoding has 1 and the window F). Exit 1 if any
output of a step differs from run() on the window of images by more than --tol.
"""
import argparse
import os
import subprocess
import sys

import numpy as np


def run(binary, inputs, out):
    args = [binary, "--output-dir", out]
    for k, v in inputs.items():
        args += ["--input", f"{k}={v}"]
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL)
    return {f[:-4]: np.load(os.path.join(out, f)) for f in os.listdir(out) if f.endswith(".npy")}


def main():
    ap = argparse.ArgumentParser()
    for a in ("--frame-run", "--rest-run", "--full-run", "--ticks", "--work"):
        ap.add_argument(a, required=True)
    ap.add_argument("--input", action="append", default=[])
    ap.add_argument("--tol", type=float, default=1e-6)
    ap.add_argument("--frames", type=int, default=3)
    a = ap.parse_args()
    other = dict(s.split("=", 1) for s in a.input)
    F = a.frames
    ticks = sorted(f for f in os.listdir(a.ticks) if f.endswith(".npy"))
    frames, encodings, worst = [], [], 0.0
    for t, name in enumerate(ticks):
        d = os.path.join(a.work, f"tick_{t:03d}")
        os.makedirs(d)
        frames.append(np.load(os.path.join(a.ticks, name)))
        encodings.append(run(a.frame_run, {"images": os.path.join(a.ticks, name)}, os.path.join(d, "frame")))
        order = [max(0, t - (F - 1) + j) for j in range(F)]  # oldest first
        rest_in = dict(other)
        for enc in encodings[-1]:
            parts = [encodings[i][enc] for i in order]
            axis = [k for k, n in enumerate(parts[0].shape) if n == 1][0]
            path = os.path.join(d, f"{enc}.window.npy")
            np.save(path, np.concatenate(parts, axis=axis))
            rest_in[f"{enc}.window"] = path
        got = run(a.rest_run, rest_in, os.path.join(d, "step"))
        images = os.path.join(d, "images.npy")
        np.save(images, np.concatenate([frames[i] for i in order], axis=1))
        want = run(a.full_run, dict(other, images=images), os.path.join(d, "run"))
        for k, w in want.items():
            if w.dtype.kind in "iub":
                err = 0.0 if np.array_equal(got[k], w) else float("inf")
            else:
                err = float(np.abs(got[k] - w).max() / max(np.abs(w).max(), 1e-30))
            worst = max(worst, err)
            if not err <= a.tol:
                print(f"tick {t}: {k}: step differs from run() on its window by {err:.3e}")
                sys.exit(1)
    print(f"{len(ticks)} ticks: every output of every step within {worst:.3e} of run() on its window")


if __name__ == "__main__":
    main()
