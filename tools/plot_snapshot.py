#!/usr/bin/python3
"""Lab-frame picture of a drumseg snapshot: the small-particle concentration
from green (all large) to red (all small), air white, the drum outline with a
dot on its first corner, and the time.  Tridisperse runs are drawn as a
three-colour mix (small red, medium blue, large green).

    /usr/bin/python3 tools/plot_snapshot.py RUN/snapshot_000048.h5 [out.png] [--stretch | --support]

--stretch (bidisperse): the colour key spans only mean ± 3 standard
deviations of the small-particle concentration in the grains (at least ±0.02),
with a colour bar, so that the weak patterns of coarse grids (S of a few
percent) show; the default key is the fixed 0 (green) to 1 (red).

--support: instead of the composition, where the sidewalls alone can hold the
grains against gravity: R = 2 mu_W p+ / (rho W g), the Coulomb sidewall
friction's largest deceleration (docs/physics.md §2) over g, from blue (R < 1: the walls
cannot hold the grains, they must be held by the bed below or flow) to red
(R > 1: the walls could hold them still against their weight alone, at any
slope; a guide, since the pressure gradient adds to the weight where p is not
hydrostatic), with the drum-frame speed's 1 mm/s contour (the edge of the
flowing layer). Under a nearly
hydrostatic p, R > 1 below a depth of W / (2 mu_W) (5.4 mm for the reference
W = 3 mm, mu_W = tan 15.5 deg): this is what lets steep or vertical grain fronts
stand in the picture.

Needs Debian's python3-h5py and python3-matplotlib (run with /usr/bin/python3).
"""
import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.cm  # noqa: E402,F401
import matplotlib.colors  # noqa: E402,F401
import matplotlib.transforms  # noqa: E402,F401
import numpy as np  # noqa: E402


def main():
    if len(sys.argv) < 2 or sys.argv[1] in ("-h", "--help"):
        print(__doc__)
        return 0 if len(sys.argv) >= 2 else 2
    args = [a for a in sys.argv[1:] if a not in ("--stretch", "--support")]
    stretch = "--stretch" in sys.argv[1:]
    support = "--support" in sys.argv[1:]
    unknown = [a for a in args if a.startswith("-")]
    if unknown or not args or len(args) > 2 or (stretch and support):
        print(f"plot_snapshot.py: bad arguments {' '.join(sys.argv[1:])}\n{__doc__}", file=sys.stderr)
        return 2
    path = args[0]
    out = args[1] if len(args) > 1 else path.rsplit(".", 1)[0] + (
        "_stretched.png" if stretch else "_support.png" if support else ".png")
    with h5py.File(path, "r") as f:
        a = f.attrs
        nx, nz, dx = int(a["nx"]), int(a["nz"]), float(a["dx"])
        x0, z0, t = float(a["x0"]), float(a["z0"]), float(a["time"])
        theta = float(a["drum_rotation_angle"])
        fl = f["fields"]
        grains = np.clip(fl["phi_grains"][...], 0, 1)
        conc = sorted(k for k in fl.keys() if k.startswith("c_"))
        names = [k[2:] for k in conc]
        c = {n: fl["c_" + n][...] for n in names}
        kappa = fl["kappa"][...]
        if support:
            import tomllib  # Python 3.11 (Debian 12); only this mode reads the config
            cfg = tomllib.loads(bytes(a["config"]).decode() if not isinstance(a["config"], str)
                                else a["config"])
            pressure = fl["pressure"][...]
            speed = np.hypot(fl["velocity"][..., 0], fl["velocity"][..., 1])
        verts = f["drum/vertices"][...] if "vertices" in f["drum"] else None
        radius = f["drum"].attrs.get("radius", None)
    # Species order in the file is alphabetical; the mixture order is in the
    # phase datasets' creation order, but colours only need small/medium/large.
    key = None
    inside = (kappa > 0) & (grains > 0.5)  # cells that hold grains
    if support:
        wall, mix = cfg["sidewall"], cfg["mixture"]
        mu_w = wall["friction"] if wall["enabled"] else 0.0
        rho = (mix["packing_fraction"] * mix["intrinsic_density"] * grains
               + mix["air_density"] * (1 - grains))
        if not cfg["drum"]["gravity"] > 0:
            print("plot_snapshot.py: --support compares with gravity, and drum.gravity is 0",
                  file=sys.stderr)
            return 2
        ratio = 2 * mu_w * np.maximum(pressure, 0) / (rho * wall["gap"] * cfg["drum"]["gravity"])
        key = matplotlib.colors.Normalize(-1, 1)
        cmap_name = "RdBu_r"
        rgb = plt.get_cmap(cmap_name)(key(np.log10(np.maximum(ratio, 1e-3))))[..., :3]
        held = float(np.mean(ratio[inside] > 1)) if inside.any() else 0.0
        slow = float(np.mean(speed[inside] < 1e-3)) if inside.any() else 0.0
        print(f"grains: R > 1 in {100 * held:.1f} % of the cells, speed < 1 mm/s in "
              f"{100 * slow:.1f} %; W / (2 mu_W) = "
              + (f"{1e3 * wall['gap'] / (2 * mu_w):.2f} mm" if mu_w > 0 else "inf (no friction)"))
    elif "small" in c and "large" in c and "medium" in c:
        rgb = np.stack([c["small"], c["large"], c["medium"]], axis=-1)
    elif stretch:
        small = c.get("small", c[names[0]])
        mean = float(np.mean(small[inside])) if inside.any() else 0.5
        half = max(3 * float(np.std(small[inside])) if inside.any() else 0.5, 0.02)
        key = matplotlib.colors.Normalize(mean - half, mean + half)
        cmap_name = "RdYlGn_r"  # green (large-rich) to red (small-rich)
        cmap = plt.get_cmap(cmap_name)
        rgb = cmap(key(small))[..., :3]
    else:
        small = c.get("small", c[names[0]])
        rgb = np.stack([small, 1 - small, np.zeros_like(small)], axis=-1)
        rgb[..., 1] *= 0.75  # a darker green for "all large"
    w = (grains * (kappa > 0))[..., None]
    img = w * rgb + (1 - w) * 1.0
    # The drum-frame image, rotated into the lab frame by Ωt about the axis.
    ct, st = np.cos(theta), np.sin(theta)
    fig, ax = plt.subplots(figsize=(6, 6), dpi=120)
    rgba = np.concatenate([img, (kappa > 0)[..., None].astype(float)], axis=-1)
    im = ax.imshow(rgba, origin="lower", extent=(x0, x0 + nx * dx, z0, z0 + nz * dx),
                   interpolation="nearest")
    rotation = matplotlib.transforms.Affine2D().rotate(theta) + ax.transData
    im.set_transform(rotation)
    if support:
        xs = x0 + dx * (np.arange(nx) + 0.5)
        zs = z0 + dx * (np.arange(nz) + 0.5)
        grain_speed = np.where(inside, speed, np.nan)
        if np.nanmax(grain_speed, initial=0) > 1e-3 > np.nanmin(grain_speed, initial=1):
            ax.contour(xs, zs, grain_speed, levels=[1e-3], colors="k", linewidths=0.8,
                       transform=rotation)
    # The view holds the drum at any rotation: its farthest point from the axis.
    if verts is not None:
        reach = float(np.max(np.hypot(verts[:, 0], verts[:, 1])))
    elif radius is not None:
        reach = float(radius)
    else:
        reach = 0.5 * np.hypot(nx, nz) * dx
    half = 1.05 * reach
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    if verts is not None:
        v = np.vstack([verts, verts[:1]])
        vx, vz = ct * v[:, 0] - st * v[:, 1], st * v[:, 0] + ct * v[:, 1]
        ax.plot(vx, vz, "k-", lw=1.5)
        ax.plot(vx[0], vz[0], "ko", ms=6)
    elif radius is not None:
        s = np.linspace(0, 2 * np.pi, 400)
        ax.plot(radius * np.cos(s), radius * np.sin(s), "k-", lw=1.5)
        ax.plot(radius * np.cos(theta), radius * np.sin(theta), "ko", ms=6)
    ax.set_aspect("equal")
    if key is not None:
        bar = fig.colorbar(matplotlib.cm.ScalarMappable(norm=key, cmap=cmap_name), ax=ax,
                           shrink=0.7)
        bar.set_label("log10 R, R = 2 mu_W p / (rho W g); line: speed 1 mm/s" if support
                      else "small-particle concentration in the grains (stretched key)")
    ax.set_title(f"t = {t:.2f} s (lab frame)")
    ax.set_xlabel("x / m")
    ax.set_ylabel("z / m")
    fig.tight_layout()
    fig.savefig(out)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
