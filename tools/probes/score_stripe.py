#!/usr/bin/python3
"""Score the rotating-stripe probe against its exact cell averages.

    /usr/bin/python3 tools/probes/score_stripe.py W RUN_DIR [RUN_DIR ...]

The probe (moments_tilt.diff, DRUMSEG_PROBE_STRIPE=W without
DRUMSEG_PROBE_LSTRIPE, laboratory frame, segregation off) starts from
c = 0.5 + 0.4 exp(−z²/2W²) inside r < 14 mm and turns it with the drum's
solid-body rotation (2.5 rpm clockwise). For each snapshot of RUN_DIR this
prints the mean |c − c_exact| over r < 11 mm, c_exact the exact solution's
cell averages (8 × 8 points a cell), the share of the exact variance
Σ (c − ½)² the run keeps, and the largest c against the exact one.
Needs Debian's python3-h5py and -numpy.
"""
import glob
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from compare_grids import concentration, load  # noqa: E402

OMEGA = 2.5 * 2 * np.pi / 60  # the benchmark's rate, clockwise


def exact_cell_averages(d, w):
    dx = d["dx"]
    xc = d["x0"] + (np.arange(d["nx"]) + 0.5) * dx
    zc = d["z0"] + (np.arange(d["nz"]) + 0.5) * dx
    X, Z = np.meshgrid(xc, zc)
    back = OMEGA * d["t"]  # turning the point back to t = 0 (the drum turns clockwise)
    acc = np.zeros_like(X)
    for b in range(8):
        for a in range(8):
            x = X + (a + 0.5 - 4) * dx / 8
            z = Z + (b + 0.5 - 4) * dx / 8
            x0 = x * np.cos(back) - z * np.sin(back)
            z0 = x * np.sin(back) + z * np.cos(back)
            acc += np.where(x0**2 + z0**2 < 14e-3**2, 0.4 * np.exp(-z0**2 / (2 * w * w)), 0)
    return X, Z, 0.5 + acc / 64


def main():
    if len(sys.argv) < 3:
        raise SystemExit(__doc__)
    w = float(sys.argv[1])
    for run in sys.argv[2:]:
        out = []
        for path in sorted(glob.glob(os.path.join(run, "snapshot_*.h5"))):
            d = load(path)
            X, Z, ex = exact_cell_averages(d, w)
            c = concentration(d["phi_small"], d["phi_grains"], np.nan)
            m = np.hypot(X, Z) < 11e-3
            kept = ((c - 0.5) ** 2)[m].sum() / ((ex - 0.5) ** 2)[m].sum()
            out.append(f"t={d['t']:.1f} s: L1 {np.abs(c - ex)[m].mean():.4f}, kept {kept:.3f}, "
                       f"max {np.nanmax(c[m]):.3f}/{ex[m].max():.3f}")
        print(run, " | ".join(out))


if __name__ == "__main__":
    main()
