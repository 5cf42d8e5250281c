#!/usr/bin/python3
"""Score prescribed-flow drum runs made on a grid turned against the finest run's.

    /usr/bin/python3 tools/probes/score_tilted.py FINE.h5 RUN.h5:ANGLE [RUN.h5:ANGLE ...]

For the probe runs of docs/transport.md ("The moments' gain is that of a
layer along the grid's rows"): the laboratory frame with the grid turned by
ANGLE degrees (moments_tilt.diff, DRUMSEG_PROBE_FRAME=0 DRUMSEG_PROBE_TILT=ANGLE),
scored against FINE, a run on an untilted grid at the same time. A drum-frame
run after whole revolutions scores with ANGLE 0 against a drum-frame FINE.
Each fine cell's grains go to the run's cell that holds its centre once turned
by ANGLE, so the run's grid need not share FINE's cell edges.

Prints per run: S; c_error (the grain-weighted mean |c − c_avg|, as in
tools/compare_grids.py); "kept", the run's Σ w (c − c̄)² over FINE's averaged
onto the run's grid (w = φ^g κ); and the parts of the shortfall of that sum
and of c_error that lie in the partly filled cells (φ^g < 0.99), beside the
share of the grains those cells hold. Needs Debian's python3-h5py and -numpy.
"""
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from compare_grids import concentration, error_terms, intensity, load  # noqa: E402


def average_onto_turned(fine, run, angle_deg):
    """FINE's (φ^s, φ^g, κ) summed over each cell of RUN, whose grid is FINE's turned by angle_deg."""
    a = np.radians(angle_deg)
    nzf, nxf = fine["kappa"].shape
    xf = fine["x0"] + (np.arange(nxf) + 0.5) * fine["dx"]
    zf = fine["z0"] + (np.arange(nzf) + 0.5) * fine["dx"]
    X, Z = np.meshgrid(xf, zf)
    x = (X * np.cos(a) + Z * np.sin(a)).ravel()
    z = (-X * np.sin(a) + Z * np.cos(a)).ravel()
    i = np.floor((x - run["x0"]) / run["dx"]).astype(int)
    j = np.floor((z - run["z0"]) / run["dx"]).astype(int)
    k = fine["kappa"].ravel()
    nz, nx = run["nz"], run["nx"]
    ok = (i >= 0) & (i < nx) & (j >= 0) & (j < nz) & (k > 0)
    idx = j[ok] * nx + i[ok]

    def total(v):
        return np.bincount(idx, v[ok], nz * nx).reshape(nz, nx)

    vk = total(k)
    safe = np.where(vk > 0, vk, 1)
    ratio2 = (run["dx"] / fine["dx"]) ** 2
    return (total(fine["phi_small"].ravel() * k) / safe, total(fine["phi_grains"].ravel() * k) / safe,
            vk / ratio2)


def main():
    if len(sys.argv) < 3:
        raise SystemExit(__doc__)
    fine = load(sys.argv[1])
    for spec in sys.argv[2:]:
        path, _, angle = spec.rpartition(":")
        if not path:
            raise SystemExit(f"{spec}: give RUN.h5:ANGLE")
        run = load(path)
        ps, pg, _ = average_onto_turned(fine, run, float(angle))
        w, m, diff = error_terms(run, ps, pg, run["kappa"])
        c = concentration(run["phi_small"], run["phi_grains"], 0)
        ca = concentration(ps, pg, 0)
        cbar = 0.5 * ((w[m] * c[m]).sum() + (w[m] * ca[m]).sum()) / w[m].sum()
        own, avg = w * (c - cbar) ** 2, w * (ca - cbar) ** 2
        part = m & (run["phi_grains"] < 0.99)
        short = (avg[m] - own[m]).sum()
        print(f"{path} (turned {float(angle):g} deg, t = {run['t']:g} s): "
              f"S {intensity(run['phi_small'], run['phi_grains'], run['kappa']):.4f}, "
              f"c_error {(w[m] * diff[m]).sum() / w[m].sum():.4f}, kept {own[m].sum() / avg[m].sum():.3f}; "
              f"partly filled cells: {w[part].sum() / w[m].sum():.3f} of the grains, "
              f"{(avg[part] - own[part]).sum() / short if short != 0 else float('nan'):.2f} of the shortfall, "
              f"{(w[part] * diff[part]).sum() / (w[m] * diff[m]).sum():.2f} of c_error")


if __name__ == "__main__":
    main()
