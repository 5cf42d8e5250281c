#!/usr/bin/python3
"""Where a run's fastest flow is: the largest speed in the air and in the
grains, snapshot by snapshot, and the time steps those would allow.

    /usr/bin/python3 tools/air_speed.py RUN [--grains 0.5] [--csv OUT.csv]

For every RUN/snapshot_*.h5 (the drum-frame cell velocity of the snapshot):
the largest speed over the cells holding at least --grains of grains (default
0.5), the largest over the others (the air and the free surface's cells), and
the CFL steps min(max_dt, cfl Δx / speed) of the run's own cfl and max_dt for
the largest speed overall and for the grains' alone. The time step of a run
is set by its fastest face (docs/performance.md); where the air's speed is
far above the grains', the air sets it. The cell speeds are |u| at cell
centres, so they differ a little from the face speeds the step uses.
Needs Debian's python3-h5py and python3-numpy.
"""
import argparse
import glob
import os
import sys
import tomllib

import h5py
import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("run")
    ap.add_argument("--grains", type=float, default=0.5, help="grain fraction of a grain cell")
    ap.add_argument("--csv", help="write the table here too")
    args = ap.parse_args()
    paths = sorted(glob.glob(os.path.join(args.run, "snapshot_*.h5")))
    if not paths:
        raise SystemExit(f"{args.run}: no snapshot_*.h5")
    rows = []
    for path in paths:
        with h5py.File(path, "r") as f:
            text = f.attrs["config"]
            text = text.decode() if isinstance(text, bytes) else text
            numerics = tomllib.loads(text).get("numerics", {})
            cfl, max_dt = numerics.get("cfl", 0.5), numerics.get("max_dt", 0.01)
            dx, t = float(f.attrs["dx"]), float(f.attrs["time"])
            v = np.array(f["fields"]["velocity"])
            grains = np.array(f["fields"]["phi_grains"])
            kappa = np.array(f["fields"]["kappa"])
        u, w = (v[..., 0], v[..., 1]) if v.shape[-1] in (2, 3) else (v[0], v[1])
        speed = np.hypot(u, w)
        inside = kappa > 0
        g = inside & (grains >= args.grains)
        a = inside & ~g
        vg = float(speed[g].max()) if g.any() else 0.0
        va = float(speed[a].max()) if a.any() else 0.0

        def step(s):
            return min(max_dt, cfl * dx / s) if s > 0 else max_dt

        rows.append((t, vg, va, step(max(vg, va)), step(vg)))
    head = "t_s,max_speed_grains_mps,max_speed_air_mps,dt_all_s,dt_grains_s"
    lines = [head] + [f"{t:g},{vg:.4g},{va:.4g},{da:.4g},{dg:.4g}" for t, vg, va, da, dg in rows]
    print("\n".join(lines))
    late = [r for r in rows if r[0] > 0]
    if late:
        air_faster = sum(1 for r in late if r[2] > 1.2 * r[1])
        ratio = np.mean([1 / r[3] for r in late]) / np.mean([1 / r[4] for r in late])
        print(f"snapshots after t = 0 where the air is over 1.2 times as fast as the grains: "
              f"{air_faster} of {len(late)}; steps per simulated second at these states, all cells "
              f"against grains only: {ratio:.2f}")
    if args.csv:
        with open(args.csv, "w") as f:
            f.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
