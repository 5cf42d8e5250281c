#!/usr/bin/python3
"""The prescribed-flow drum's avalanche as a closed 1-D column: segregation and
diffusion alone, across the layer, on several grids, to see whether a grid
resolves the layer's top when nothing else acts.

    /usr/bin/python3 tools/segregation_column.py [--time T] [--grids 6,12,24,48] [--ref 96]

A packed column of the 50:50 small/large mixture, 6 mm deep (the avalanche's
5 mm and the bed under it), starts mixed and segregates for T seconds with
the reference laws (docs/physics.md): the shear rate of the prescribed-flow
drum's layer at mid-length (11.7 1/s, configs/verify/kinematic_drum.toml) and
the hydrostatic pressure below its free top. The scheme is the solver's
(docs/transport.md), written out in 1-D: superbee face states of the
concentration, the segregation swap of the donor's and receiver's face
states with f the mean of the two cells' (each the mean over 8 points of the
cell, as the benchmark samples ‖D‖ and p), central diffusion, SSP-RK2.
Printed: each grid's top four cells against the finest grid (--ref cells)
averaged onto it, and the grain-weighted mean |c − c_avg|. This is a model
of the scheme, not the solver: it isolates the segregation across the layer
from the 2-D transport that carries the layer along and lays it down.
Needs Debian's python3-numpy.
"""
import argparse

import numpy as np

B, C, E, A_DIFF, A_PACK, PHI_C = 0.7125, 0.2712, 2.0957, 0.04, 9.0, 0.2
RHO_G = 0.6 * 2500 * 9.81          # Φ ρ* |g|, Pa per metre of depth
D_SMALL, D_LARGE = 0.35e-3, 0.7e-3
STRAIN = 11.7                       # 1/s
DEPTH = 6e-3


def packing(c):
    """𝓕 of the small–large pair at small-grain concentration c (R = 2)."""
    lam = np.maximum(0.0, 1 - c / PHI_C)
    return (1 + E * lam) / (1 + A_PACK * c * (1 - c))


def velocity_scale(c, depth):
    dbar = c * D_SMALL + (1 - c) * D_LARGE
    return 2 * B * (RHO_G / 0.6) * STRAIN * dbar**2 / (C * (RHO_G / 0.6) * dbar + RHO_G * depth)


def superbee(a, b):
    s = np.maximum(np.minimum(2 * np.abs(a), np.abs(b)), np.minimum(np.abs(a), 2 * np.abs(b)))
    return np.where(a * b > 0, np.sign(a) * s, 0.0)


def run(n, t_end):
    dz = DEPTH / n
    sub = (np.arange(n)[:, None] + (np.arange(8)[None, :] + 0.5) / 8) * dz  # depths
    c = np.full(n, 0.5)

    def rate(c):
        cc = np.clip(c, 0, 1)
        s = superbee(np.r_[0, np.diff(cc)], np.r_[np.diff(cc), 0])
        top, bottom = np.clip(cc - s / 2, 0, 1), np.clip(cc + s / 2, 0, 1)
        f = velocity_scale(cc[:, None], sub).mean(axis=1) * packing(cc)
        seg = 0.5 * (f[:-1] + f[1:]) * bottom[:-1] * (1 - top[1:])   # small down
        dif = 2 * A_DIFF * STRAIN * (cc * D_SMALL + (1 - cc) * D_LARGE) ** 2
        net = seg + 0.5 * (dif[:-1] + dif[1:]) / dz * (cc[:-1] * (1 - cc[1:]) - (1 - cc[:-1]) * cc[1:])
        flux = np.r_[0, net, 0]
        return -(flux[1:] - flux[:-1]) / dz

    dt, t = 0.4 * dz / 0.012, 0.0
    while t < t_end - 1e-12:
        h = min(dt, t_end - t)
        c1 = c + h * rate(c)
        c = 0.5 * (c + c1 + h * rate(c1))
        t += h
    return c


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--time", type=float, default=0.5, help="s (default 0.5)")
    ap.add_argument("--grids", default="6,12,24,48", help="cells over the 6 mm")
    ap.add_argument("--ref", type=int, default=96, help="cells of the finest grid")
    args = ap.parse_args()
    ref = run(args.ref, args.time)
    print(f"t = {args.time:g} s; finest grid {DEPTH / args.ref * 1e3:g} mm")
    print("dz_mm,top four cells,finest averaged onto them,mean |c - c_avg|")
    for n in (int(v) for v in args.grids.split(",")):
        if args.ref % n:
            raise SystemExit(f"--ref {args.ref} is not a multiple of {n}")
        c = run(n, args.time)
        avg = ref.reshape(n, args.ref // n).mean(axis=1)
        print(f"{DEPTH / n * 1e3:g},{np.round(c[:4], 3).tolist()},{np.round(avg[:4], 3).tolist()},"
              f"{np.abs(c - avg).mean():.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
