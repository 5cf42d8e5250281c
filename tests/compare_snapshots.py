"""Compare two drumseg snapshots dataset by dataset: each may differ by at most
TOL times the largest magnitude of that dataset (round-off of reductions in a
different order, e.g. another thread count). Prints the worst relative
difference per dataset."""
import sys

import h5py
import numpy as np


def datasets(f):
    out = {}
    f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return out


a_path, b_path, tol = sys.argv[1], sys.argv[2], float(sys.argv[3])
with h5py.File(a_path, "r") as fa, h5py.File(b_path, "r") as fb:
    a, b = datasets(fa), datasets(fb)
assert a.keys() == b.keys(), f"different datasets: {set(a) ^ set(b)}"
worst = 0.0
for name in sorted(a):
    scale = max(np.abs(a[name]).max(), 1e-300)
    rel = np.abs(a[name] - b[name]).max() / scale
    worst = max(worst, rel)
    print(f"{name}: max |difference| / max |value| = {rel:.3g}")
print(f"worst {worst:.3g} (tolerance {tol:g})")
sys.exit(0 if worst <= tol else 1)
