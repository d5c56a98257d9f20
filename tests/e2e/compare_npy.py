"""Compares every REF_DIR/<name>.npy with GOT_DIR/<name>.npy.

The error measure is max|got - ref| / max|ref| per output: relative to the
output's scale, so that near-zero elements do not dominate. Exits 1 if any
output exceeds --tol, or is missing, or differs in shape or dtype.

With --every-output, every .npy in GOT_DIR (all the outputs the run wrote)
is compared too, and each must have a reference: a run's extra outputs are
never left unchecked.

usage: compare_npy.py REF_DIR GOT_DIR [--tol 1e-4] [--only NAME ...] [--every-output]
"""
import argparse
import os
import sys

import numpy as np


def main():
    p = argparse.ArgumentParser()
    p.add_argument("ref_dir")
    p.add_argument("got_dir")
    p.add_argument("--tol", type=float, default=1e-4)
    p.add_argument("--only", nargs="*", help="compare only these outputs")
    p.add_argument("--every-output", action="store_true",
                   help="also compare every .npy of GOT_DIR (each needs a reference)")
    a = p.parse_args()
    names = a.only or sorted(f[:-4] for f in os.listdir(a.ref_dir) if f.endswith(".npy"))
    if a.every_output:
        got_names = sorted(f[:-4] for f in os.listdir(a.got_dir) if f.endswith(".npy"))
        if not got_names:
            sys.exit(f"compare_npy: the run wrote no .npy in {a.got_dir}")
        missing = [n for n in got_names if not os.path.exists(os.path.join(a.ref_dir, n + ".npy"))]
        if missing:
            sys.exit(f"compare_npy: outputs without a reference in {a.ref_dir}: {', '.join(missing)}")
        names = sorted(set(a.only or []) | set(got_names))
    if not names:
        sys.exit(f"compare_npy: no .npy files in {a.ref_dir}")
    ok = True
    for n in names:
        ref = np.load(os.path.join(a.ref_dir, n + ".npy"))
        path = os.path.join(a.got_dir, n + ".npy")
        if not os.path.exists(path):
            print(f"{n}: MISSING {path}")
            ok = False
            continue
        got = np.load(path)
        if got.shape != ref.shape or got.dtype != ref.dtype:
            print(f"{n}: got {got.dtype}{list(got.shape)}, expected {ref.dtype}{list(ref.shape)}")
            ok = False
            continue
        if not np.issubdtype(ref.dtype, np.floating):
            same = np.array_equal(got, ref)
            print(f"{n}: {'identical' if same else 'DIFFERENT'} ({ref.dtype}{list(ref.shape)})")
            ok &= same
            continue
        abs_err = float(np.max(np.abs(got.astype(np.float64) - ref))) if ref.size else 0.0
        scale = float(np.max(np.abs(ref))) if ref.size else 1.0
        rel = abs_err / scale if scale > 0 else abs_err
        good = np.isfinite(got).all() and rel <= a.tol
        print(f"{n}: max_abs_err={abs_err:.3e} max_rel_err={rel:.3e} (tol {a.tol:g}) {'ok' if good else 'FAIL'}")
        ok &= bool(good)
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
