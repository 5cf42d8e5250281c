#!/usr/bin/env bash
# docs/physics.md §6.3 through `drumseg run configs/verify/shear_cell.toml`: at about 50
# cells across the flowing depth the steady profile is within 2 % of V0 of the
# exact one, the error at least halves when Δz halves, and the flowing depth
# (u < 1e-4 V0) is within 3 % of 1.1175 mm.
# Exits non-zero when a criterion fails; the test suite runs it (ctest
# shear_cell). Extra arguments go to both runs, e.g. --set numerics.eta_max=1e5.
# Usage: tools/verify_shear_cell.sh [DRUMSEG [WORK_DIR [extra --set options]]]
set -euo pipefail
src=$(cd "$(dirname "$0")/.." && pwd)
drumseg=${1:-$src/build/drumseg} work=${2:-$src/runs/verify_shear_cell}
shift $(( $# > 2 ? 2 : $# ))
rm -rf "$work" && mkdir -p "$work"
cfg="$src/configs/verify/shear_cell.toml"
"$drumseg" run "$cfg" --out "$work/coarse" --set numerics.cells_across=56 "$@" | tee "$work/coarse.log"
"$drumseg" run "$cfg" --out "$work/fine" "$@" | tee "$work/fine.log"
/usr/bin/python3 - "$work" <<'PY'
import sys, numpy as np
work = sys.argv[1]
V0, h = 0.1, 1.1175e-3
def load(name):
    d = np.genfromtxt(f"{work}/{name}/profile.csv", delimiter=",", names=True)
    return d["z_m"], d["u_mps"], d["u_exact_mps"]
errs = {}
for name in ("coarse", "fine"):
    z, u, ue = load(name)
    errs[name] = np.abs(u - ue).max()
    i = np.where(u >= 1e-4 * V0)[0][-1]
    depth = -(z[i] - (z[i] - z[i + 1]) * (u[i] - 1e-4 * V0) / (u[i] - u[i + 1]))
    print(f"{name}: {len(z)} cells, dz = {z[0]-z[1]:.3g} m ({h/(z[0]-z[1]):.1f} across h), "
          f"max error {errs[name]/V0*100:.3f} % of V0, flowing depth {depth*1e3:.4f} mm "
          f"({(depth/h-1)*100:+.2f} %)")
    if name == "fine":
        assert errs[name] <= 0.02 * V0, "error above 2 % of V0"
        assert abs(depth / h - 1) <= 0.03, "flowing depth off by more than 3 %"
ratio = errs["coarse"] / errs["fine"]
print(f"error ratio coarse/fine = {ratio:.2f}")
assert ratio >= 2, "error does not halve with dz"
PY
echo "shear cell: OK"
