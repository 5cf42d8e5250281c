#!/usr/bin/python3
"""Where a coarse grid's S falls short: snapshots of one case on several grids
at the same time, the finest averaged onto each coarser grid.

    /usr/bin/python3 tools/compare_grids.py FINE.h5 COARSE.h5 [COARSE.h5 ...] \\
        [-o OUT.png] [--at X1,X2,...] [--wall A1,A2,...]

Prints, for each coarser grid: S on that grid; S of the finest snapshot
averaged onto it (each coarse cell gets the finest cells' small-grain and
grain volume inside it, so the concentration is what a perfect solution
projected onto that grid would hold); and c_error, the grain-weighted mean
|c − c_avg| of the coarse grid's concentration against that average, with
the order at which it falls from grid to grid; for the prescribed-flow
drum also c_error of the layer along the free surface, in 10 mm bins. If
the two S of the finest (its own and averaged) are close, the coarse grid
could hold the fine answer and its shortfall is in how it gets there, not
in the measure. A scheme can raise S while its field moves away from the
finest one (fronts steepened too much, or moved): c_error tells.

The figure (default OUT: compare_grids.png beside FINE.h5): the small-grain
concentration c against depth below the free surface at positions X along
it (laboratory frame, metres from the drum's centre; default -0.02,0,0.02),
for every grid; and a map, in the drum's frame, of the first COARSE grid's c
minus the finest's averaged onto it. The depth needs the flat free surface
of the prescribed-flow drum (`problem.kind = "kinematic"`, the snapshot's
/drum attribute surface_height_t0); for other runs only the S are printed
and the map drawn. With --wall (circle drums), a second row: c against the distance
from the wall along drum-frame radii at angles A (degrees), each grid's own
cells (packed ones, φ^g > 0.3) in bins of its cell size: the deposit the
avalanche lays along the wall.

The grids must share the drum and the cell edges of the coarser ones must
lie on edges of the finest (cells_across a multiple, as tools/kinematic_study.sh
runs them). Needs Debian's python3-h5py, -numpy and -matplotlib.
"""
import argparse
import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def load(path):
    with h5py.File(path, "r") as f:
        a = f.attrs
        fl = f["fields"]
        small = [k for k in fl if k.startswith("phi_") and k not in ("phi_air", "phi_grains")]
        if "phi_small" not in fl:
            raise SystemExit(f"{path}: no phi_small field (species {small}); a bidisperse small/large run is needed")
        d = {k: np.array(fl[k]) for k in ("kappa", "phi_small", "phi_grains")}
        d.update(nx=int(a["nx"]), nz=int(a["nz"]), dx=float(a["dx"]), x0=float(a["x0"]),
                 z0=float(a["z0"]), t=float(a["time"]), theta=float(a["drum_rotation_angle"]),
                 path=path)
        d["surface"] = f["drum"].attrs.get("surface_height_t0") if "drum" in f else None
        shape = f["drum"].attrs.get("shape") if "drum" in f else None
        circle = shape is not None and (shape.decode() if isinstance(shape, bytes) else shape) == "circle"
        d["radius"] = float(f["drum"].attrs["radius"]) if circle else None
    return d


def concentration(ps, pg, empty):
    """c = φ^s/φ^g, `empty` where a cell holds no grains."""
    return np.where(pg > 0, ps / np.where(pg > 0, pg, 1), empty)


def variance_terms(ps, pg, k):
    """Per cell w (c − c̄)², w = φ^g κ, and c̄ (SPEC §5's weights)."""
    w = pg * k
    cbar = (ps * k)[w > 0].sum() / w[w > 0].sum()
    return w * (concentration(ps, pg, 0) - cbar) ** 2, cbar


def intensity(ps, pg, k):
    """Danckwerts S over the grains, each cell weighted by φ^g κ (SPEC §5)."""
    terms, cbar = variance_terms(ps, pg, k)
    w = pg * k
    return float(np.sqrt(terms[w > 0].sum() / (cbar * (1 - cbar) * w[w > 0].sum())))


def average_onto(fine, coarse):
    """The finest grid's volumes summed over each coarse cell: (φ^s, φ^g, κ) there."""
    r = coarse["dx"] / fine["dx"]
    ri = int(round(r))
    ox = (coarse["x0"] - fine["x0"]) / fine["dx"]
    oz = (coarse["z0"] - fine["z0"]) / fine["dx"]
    if abs(r - ri) > 1e-6 or abs(ox - round(ox)) > 1e-6 or abs(oz - round(oz)) > 1e-6:
        raise SystemExit(f"{coarse['path']}: its cells are not unions of {fine['path']}'s "
                         f"(ratio {r:.4f}, offset {ox:.3f}, {oz:.3f} cells)")
    ox, oz = int(round(ox)), int(round(oz))
    nz, nx = coarse["nz"], coarse["nx"]

    def blocks(a):
        full = np.zeros((nz * ri, nx * ri))
        # fine cell (J, I) lies in coarse cell ((J - oz) // ri, (I - ox) // ri)
        js, is_ = max(0, oz), max(0, ox)
        je, ie = min(a.shape[0], oz + nz * ri), min(a.shape[1], ox + nx * ri)
        full[js - oz:je - oz, is_ - ox:ie - ox] = a[js:je, is_:ie]
        return full.reshape(nz, ri, nx, ri).sum(axis=(1, 3))

    k = fine["kappa"]
    vk = blocks(k)
    safe = np.where(vk > 0, vk, 1)
    return blocks(fine["phi_small"] * k) / safe, blocks(fine["phi_grains"] * k) / safe, vk / ri**2


def error_terms(coarse, ps, pg, k):
    """c_error's parts per cell: the weight κ min(φ^g, φ^g_avg), the cells that
    hold grains on both grids, and |c − c_avg|."""
    gc = coarse["phi_grains"]
    w = np.minimum(gc, pg) * k
    m = (w > 0) & (gc > 1e-9) & (pg > 1e-9)
    diff = np.abs(concentration(coarse["phi_small"], gc, 0) - concentration(ps, pg, 0))
    return w, m, diff


def field_error(coarse, ps, pg, k):
    """Mean |c − c_avg| over the grains, c_avg that of the finest averaged onto
    the coarse grid; each cell weighted by κ min(φ^g, φ^g_avg), so cells that
    hold grains on both grids count by the grains they share. S can rise
    while the field moves away from the finest one (a scheme that steepens
    fronts too much, or moves them, can raise it); this measures the field."""
    w, m, diff = error_terms(coarse, ps, pg, k)
    return float((w[m] * diff[m]).sum() / w[m].sum())


def cell_centres(d):
    """The cell centres (x, z) of a snapshot's grid, drum frame, metres."""
    xc = d["x0"] + (np.arange(d["nx"]) + 0.5) * d["dx"]
    zc = d["z0"] + (np.arange(d["nz"]) + 0.5) * d["dx"]
    return np.meshgrid(xc, zc)


def lab_centres(d):
    """The cell centres turned into the laboratory frame by the drum's angle."""
    xd, zd = cell_centres(d)
    c, s = np.cos(d["theta"]), np.sin(d["theta"])
    return c * xd - s * zd, s * xd + c * zd


def error_along_surface(coarse, ps, pg, k, bin_width=0.01, depth=3e-3):
    """c_error of the cells within `depth` of the flat free surface (and up
    to half that above it), in bins of `bin_width` along it (laboratory
    frame, metres from the drum's centre): (bin centre, c_error) pairs."""
    xl, zl = lab_centres(coarse)
    below = coarse["surface"] - zl
    w, m, diff = error_terms(coarse, ps, pg, k)
    m = m & (below < depth) & (below > -depth / 2)
    edges = np.arange(np.floor(xl[m].min() / bin_width), np.ceil(xl[m].max() / bin_width) + 1) * bin_width
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        mm = m & (xl >= a) & (xl < b)
        if w[mm].sum() > 0:
            out.append(((a + b) / 2, float((w[mm] * diff[mm]).sum() / w[mm].sum())))
    return out


def deficit_by_region(coarse, ps, pg, k):
    """Split Σ w (c − c̄)² of the averaged finest minus that of the coarse grid
    over three regions set by the averaged finest's c: large-rich (c < 0.2),
    small-rich (c > 0.6) and between; each share of the total difference."""
    tf = variance_terms(ps, pg, k)[0]
    tc = variance_terms(coarse["phi_small"], coarse["phi_grains"], coarse["kappa"])[0]
    cf = concentration(ps, pg, 0.5)
    total = tf.sum() - tc.sum()
    out = []
    for name, m in (("large-rich (c < 0.2)", cf < 0.2), ("between", (cf >= 0.2) & (cf <= 0.6)),
                    ("small-rich (c > 0.6)", cf > 0.6)):
        out.append((name, float((tf[m].sum() - tc[m].sum()) / total) if total != 0 else 0.0))
    return out


def profile(d, x_lab, half_width):
    """Depth below the free surface and c of the cells with grains whose centre
    is within half_width of x_lab (laboratory frame), sorted by depth."""
    xl, zl = lab_centres(d)
    m = (np.abs(xl - x_lab) < half_width) & (d["phi_grains"] > 1e-3) & (d["kappa"] > 0)
    depth = (d["surface"] - zl)[m]
    conc = concentration(d["phi_small"], d["phi_grains"], 0)[m]
    o = np.argsort(depth)
    return depth[o], conc[o]


def along_radius(d, angle_deg, half_width_deg=1.5):
    """Distance from the wall of a circular drum and the mean c of the packed
    cells (φ^g > 0.3) within half_width_deg of a drum-frame radius, in bins of
    one cell."""
    xd, zd = cell_centres(d)
    ang = np.degrees(np.arctan2(zd, xd))
    off = (ang - angle_deg + 180) % 360 - 180
    m = (np.abs(off) < half_width_deg) & (d["phi_grains"] > 0.3) & (d["kappa"] > 0)
    dist = d["radius"] - np.hypot(xd, zd)[m]
    conc = concentration(d["phi_small"], d["phi_grains"], 0)[m]
    bins = np.floor(dist / d["dx"]).astype(int)
    keep = bins >= 0
    out_d, out_c = [], []
    for b in np.unique(bins[keep]):
        out_d.append((b + 0.5) * d["dx"])
        out_c.append(conc[keep][bins[keep] == b].mean())
    return np.array(out_d), np.array(out_c)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("fine")
    ap.add_argument("coarse", nargs="+")
    ap.add_argument("-o", "--out")
    ap.add_argument("--at", default="-0.02,0,0.02", help="positions along the surface, m (lab frame)")
    ap.add_argument("--wall", default="",
                    help="drum-frame angles (degrees, circle drums): add a row of c against the "
                         "distance from the wall along those radii")
    args = ap.parse_args()
    fine = load(args.fine)
    coarse = [load(p) for p in args.coarse]
    for c in coarse:
        if abs(c["t"] - fine["t"]) > 1e-9:
            raise SystemExit(f"{c['path']}: t = {c['t']} s, {fine['path']}: t = {fine['t']} s")
    s_fine = intensity(fine["phi_small"], fine["phi_grains"], fine["kappa"])
    print(f"t = {fine['t']:g} s; finest grid dx = {fine['dx'] * 1e3:g} mm: S = {s_fine:.4f}")
    print("dx_mm,S_grid,S_finest_averaged_onto_it,S_finest,grid_vs_finest,averaged_vs_finest,"
          "c_error")
    maps, shares, errors, along = {}, [], [], []
    for c in sorted(coarse, key=lambda d: -d["dx"]):
        ps, pg, k = average_onto(fine, c)
        s_avg = intensity(ps, pg, k)
        s_c = intensity(c["phi_small"], c["phi_grains"], c["kappa"])
        err = field_error(c, ps, pg, k)
        errors.append((c["dx"], err))
        if fine["surface"] is not None:
            along.append((c["dx"], error_along_surface(c, ps, pg, k)))
        print(f"{c['dx'] * 1e3:g},{s_c:.4f},{s_avg:.4f},{s_fine:.4f},"
              f"{s_c / s_fine - 1:+.3f},{s_avg / s_fine - 1:+.3f},{err:.4f}")
        maps[c["path"]] = (c, np.where(pg > 1e-9, concentration(ps, pg, 0), np.nan))
        shares.append((c["dx"], deficit_by_region(c, ps, pg, k)))

    for (dx0, e0), (dx1, e1) in zip(errors, errors[1:]):
        if e0 > 0 and e1 > 0 and dx0 != dx1:
            print(f"c_error from {dx0 * 1e3:g} to {dx1 * 1e3:g} mm: ratio {e0 / e1:.2f}, "
                  f"order {np.log(e0 / e1) / np.log(dx0 / dx1):.2f}")
    if along:
        print("c_error of the layer (cells from 3 mm below the free surface to 1.5 mm above it), "
              "in 10 mm bins along the surface (laboratory x, mm):")
        for dx, bins in along:
            print(f"  dx = {dx * 1e3:g} mm: " + " ".join(f"{x * 1e3:+.0f}:{e:.3f}" for x, e in bins))
    print("where the coarse grid's S² falls short of the averaged finest's, by the averaged "
          "finest's c (share of the deficit of Σ w (c − c̄)²):")
    for dx, sh in shares:
        print(f"  dx = {dx * 1e3:g} mm: " + ", ".join(f"{name} {v:+.2f}" for name, v in sh))
    positions = [float(v) for v in args.at.split(",")] if fine["surface"] is not None else []
    walls = [float(v) for v in args.wall.split(",")] if args.wall else []
    if walls and fine["radius"] is None:
        raise SystemExit(f"{args.fine}: --wall needs a circular drum")
    ncol = max(len(positions) + 1, len(walls))
    fig, axes = plt.subplots(2 if walls else 1, ncol, figsize=(4.2 * ncol, 4.2 * (2 if walls else 1)),
                             squeeze=False)
    ax = axes[0]
    grids = [fine] + sorted(coarse, key=lambda d: d["dx"])

    def panel(a, curve, xlim, xlabel, title):
        """c against a distance, one curve per grid (curve(d) gives both)."""
        for d in grids:
            dist, cc = curve(d)
            a.plot(dist * 1e3, cc, ".-", ms=3, lw=1, label=f"Δx = {d['dx'] * 1e3:g} mm")
        a.set_xlim(*xlim)
        a.set_ylim(0, 1)
        a.set_xlabel(xlabel)
        a.set_ylabel("concentration of small")
        a.set_title(title)
        a.grid(alpha=0.3)
        a.legend(fontsize=7)

    for a, angle in zip(axes[1] if walls else [], walls):
        panel(a, lambda d: along_radius(d, angle), (0, 20), "distance from the wall (mm)",
              f"drum-frame radius at {angle:g}°")
    if walls:
        for a in list(axes[1][len(walls):]) + list(ax[len(positions) + 1:]):
            a.axis("off")
    for a, x in zip(ax, positions):
        panel(a, lambda d: profile(d, x, 0.51 * d["dx"]), (-1.5, 10),
              "depth below the free surface (mm)", f"x = {x * 1e3:g} mm along the surface")
    c, cf = maps[coarse[0]["path"]]
    cc = np.where(c["phi_grains"] > 1e-9, concentration(c["phi_small"], c["phi_grains"], 0), np.nan)
    ext = [c["x0"], c["x0"] + c["nx"] * c["dx"], c["z0"], c["z0"] + c["nz"] * c["dx"]]
    am = ax[len(positions)]  # the map, after the profiles in the first row
    im = am.imshow(cc - cf, origin="lower", cmap="bwr", vmin=-0.5, vmax=0.5, extent=[e * 1e3 for e in ext])
    am.set_title(f"c at Δx = {c['dx'] * 1e3:g} mm minus\nΔx = {fine['dx'] * 1e3:g} mm averaged onto it (drum frame)",
                 fontsize=9)
    am.set_xlabel("x (mm)")
    plt.colorbar(im, ax=am, fraction=0.046)
    fig.suptitle(f"t = {fine['t']:g} s", fontsize=10)
    fig.tight_layout()
    out = args.out or (args.fine.rsplit("/", 1)[0] + "/compare_grids.png" if "/" in args.fine
                       else "compare_grids.png")
    fig.savefig(out, dpi=90)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
