#!/usr/bin/python3
"""Where the viscous CG's slow modes live: the deflation space that a run with
`numerics.viscous_deflation = k` keeps in its checkpoint (the Ritz vectors of
the preconditioned viscous operator with the smallest Ritz values theta,
docs/performance.md, "Deflation"), drawn on the drum-frame grid with the
grains' outline.

    /usr/bin/python3 tools/plot_deflation_space.py RUN/checkpoint.h5 [out.png] [--vectors N] [--zoom X0 X1 Z0 Z1]

For each of the first N vectors (default 3) it draws log10 of the velocity's
magnitude (cell-centred, over the vector's largest) with the contours
phi_grains = 0.01 (cyan), 0.5 (white) and 0.99 (yellow), and prints theta and
the shares of the vector's squared norm in the air (phi_grains < 0.01), across
the interface and in the grains (phi_grains > 0.99). --zoom limits the
pictures to cells X0..X1, Z0..Z1 (column and row indices of the checkpoint's
arrays, ghost cells included).

Needs Debian's python3-h5py and python3-matplotlib (run with /usr/bin/python3).
"""
import argparse
import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def centred(du, dw):
    """Cell-centred components of a MAC pair (u on x-faces, w on z-faces)."""
    return 0.5 * (du[:, 1:] + du[:, :-1]), 0.5 * (dw[1:, :] + dw[:-1, :])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoint")
    ap.add_argument("out", nargs="?", default=None)
    ap.add_argument("--vectors", type=int, default=3)
    ap.add_argument("--zoom", type=int, nargs=4, metavar=("X0", "X1", "Z0", "Z1"))
    a = ap.parse_args()
    with h5py.File(a.checkpoint, "r") as f:
        if "deflation_ritz" not in f:
            sys.exit(f"{a.checkpoint}: no deflation space (run with numerics.viscous_deflation > 0)")
        theta = f["deflation_ritz"][:]
        wu, ww = f["deflation_u"][:], f["deflation_w"][:]
        phi = f["phase_fraction"][:]
    grains = phi[:-1].sum(axis=0)  # the last phase is the air
    n = min(a.vectors, len(theta))
    if n == 0:
        sys.exit(f"{a.checkpoint}: the deflation space holds no vector")
    fig, axes = plt.subplots(1, n, figsize=(6.5 * n, 5.5), squeeze=False)
    print("vector  theta       air    interface  grains")
    for k in range(n):
        uc, wc = centred(wu[k], ww[k])
        m2 = uc**2 + wc**2
        tot = m2.sum()
        air = m2[grains < 0.01].sum() / tot
        mid = m2[(grains >= 0.01) & (grains <= 0.99)].sum() / tot
        bed = m2[grains > 0.99].sum() / tot
        print(f"{k:6d}  {theta[k]:.3e}  {air:.3f}  {mid:.3f}      {bed:.3f}")
        ax = axes[0][k]
        mag = np.sqrt(m2)
        im = ax.imshow(np.log10(mag / mag.max() + 1e-8), origin="lower", vmin=-4, vmax=0, cmap="magma")
        ax.contour(grains, [0.01, 0.5, 0.99], colors=["c", "w", "y"], linewidths=0.7)
        if a.zoom:
            ax.set_xlim(a.zoom[0], a.zoom[1])
            ax.set_ylim(a.zoom[2], a.zoom[3])
        ax.set_title(f"vector {k}: theta = {theta[k]:.2g}; air {air:.0%}, grains {bed:.0%}")
        ax.set_xlabel("column")
        ax.set_ylabel("row")
    fig.colorbar(im, ax=axes[0][n - 1], label="log10 |v| / max |v|")
    out = a.out or a.checkpoint.rsplit(".", 1)[0] + "_deflation.png"
    fig.savefig(out, dpi=80, bbox_inches="tight")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
