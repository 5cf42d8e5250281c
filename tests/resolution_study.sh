#!/usr/bin/env bash
# tools/resolution_study.sh on two small grids: a grid stopped by SIGTERM still
# gets its S(t) up to where it got into the figure and the table, and the
# script exits with drumseg's status; rerun, it continues that grid from its
# checkpoint (before a grid listed ahead of it) and runs the next; the table's
# S at given times is the time series' (linear between rows; at the end the
# summary's S); a third run skips the finished grids.
# Usage: resolution_study.sh DRUMSEG SOURCE_DIR WORK_DIR
set -euo pipefail
drumseg=$1 src=$2 work=$3
rm -rf "$work" && mkdir -p "$work"
out=$work/study
export DRUMSEG=$drumseg RESOLUTION_GRIDS="a 48;b 32" RESOLUTION_TIMES="0.2,0.35,2"
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-2}
common=(--set output.diagnostics_interval=0.1 --set output.snapshot_interval=2
        --set output.frame_interval=0 --set output.movie=false)
study=$src/tools/resolution_study.sh

# 1. Stop grid a once it has written a few diagnostics rows (its end, 100 s,
# is far: it cannot finish first; the restarts below end it at 2 s).
"$study" "$out" "${common[@]}" --set run.end_time=100 > "$work/first.log" 2>&1 &
pid=$!
# A failure below must not leave that study (to 100 s) running.
trap 'pkill -TERM -P $pid 2> /dev/null; kill $pid 2> /dev/null || true' EXIT
for _ in $(seq 600); do
  [ -f "$out/dxa/timeseries.csv" ] && [ "$(wc -l < "$out/dxa/timeseries.csv")" -ge 4 ] && break
  sleep 0.1
done
name=$(basename "$drumseg")
child=$(pgrep -P $pid -x "${name:0:15}" || true)  # (a process name has at most 15 characters)
[ -n "$child" ] || { echo "grid a not running"; cat "$work/first.log"; exit 1; }
kill -TERM $child
wait $pid && st=0 || st=$?
[ $st -eq 143 ] || { echo "stopped study: status $st, expected 143"; cat "$work/first.log"; exit 1; }
trap - EXIT
grep -q "dx a stopped (status 143)" "$work/first.log"
[ -f "$out/S_resolution.png" ] && [ -f "$out/dxa/checkpoint.h5" ] && [ ! -d "$out/dxb" ] \
  || { echo "after the stop: no figure, no checkpoint of a, or b started"; ls "$out"; exit 1; }
row=$(grep '^a,' "$out/S_resolution.csv")
IFS=, read -r _ cells status t_end steps _ <<< "$row"
[ "$cells" = 48 ] && [ "$status" = interrupted ] || { echo "row after stop: $row"; exit 1; }
/usr/bin/python3 - "$t_end" "$out/dxa/summary.json" <<'PY'
import json, sys
t, t_ck = float(sys.argv[1]), json.load(open(sys.argv[2]))["t_s"]
assert 0.2 <= t < 100 and abs(t - t_ck) <= 1e-9 * t_ck, ("stopped grid's end, checkpoint's t", t, t_ck)
PY
[ "$(awk -F, 'END {print $NF}' <<< "$row")" = nan ] || { echo "S past the end not nan: $row"; exit 1; }

# 2. Rerun, b listed first: a continues from its checkpoint first, then b runs.
RESOLUTION_GRIDS="b 32;a 48" "$study" "$out" "${common[@]}" --set run.end_time=2 > "$work/second.log" 2>&1
[ "$(grep -E -o "dx a: continuing from|dx b \(32 cells across\)" "$work/second.log" | tr '\n' ,)" \
  = "dx a: continuing from,dx b (32 cells across)," ] || { echo "second run's order"; cat "$work/second.log"; exit 1; }
/usr/bin/python3 - "$out" <<'PY'
import csv, json, sys
out = sys.argv[1]
rows = {r["grid"]: r for r in csv.DictReader(open(out + "/S_resolution.csv"))}
assert sorted(rows) == ["a", "b"], rows
for g, r in rows.items():
    ts = [(float(x["t_s"]), float(x["S"])) for x in csv.DictReader(open(f"{out}/dx{g}/timeseries.csv"))]
    summ = json.load(open(f"{out}/dx{g}/summary.json"))
    S = dict((round(t, 9), s) for t, s in ts)
    assert r["status"] == "finished" and float(r["t_end_s"]) == 2, r
    assert int(r["steps"]) == summ["steps"] > 0, (r, summ["steps"])
    assert abs(float(r["S_0.2"]) - S[0.2]) <= 1e-6 * abs(S[0.2]), (r, S[0.2])
    mid = 0.5 * (S[0.3] + S[0.4])  # 0.35 s, linear between the rows
    assert abs(float(r["S_0.35"]) - mid) <= 1e-6 * abs(mid), (r, S[0.3], S[0.4])
    assert S[0.3] != S[0.4]  # (else the interpolation would go unchecked)
    assert abs(float(r["S_2"]) - summ["S"]) <= 1e-6 * summ["S"], (r, summ["S"])
print("table checked:", {g: (r["S_0.35"], r["S_2"]) for g, r in rows.items()})
PY

# 3. A third run (no --set) skips both.
"$study" "$out" > "$work/third.log" 2>&1
[ "$(grep -c "finished before, skipped" "$work/third.log")" = 2 ]
echo "resolution study: stop, continue and skip checked"
