#!/usr/bin/env bash
# Checkpoint/restart: a run to 2T in one go, one to T restarted to 2T, one
# killed with SIGKILL and one stopped with SIGTERM, both restarted: all four
# end with the same fields, bit for bit, and the same time series; so do a
# run with the deflated viscous CG and its restart, and one with a finer
# transport grid. Reused
# output folders: a fresh run over a finished or failed run deletes its
# files, over an unfinished one it is refused, into a live one always.
# Usage: restart.sh DRUMSEG SOURCE_DIR WORK_DIR
set -euo pipefail
drumseg=$1 src=$2 work=$3
source "$src/tests/lib.sh"  # stops what runs in the background on exit; wait_until
rm -rf "$work" && mkdir -p "$work"
cfg="$src/configs/triangle_fill70_small50.toml"
# 40 cells across: the avalanche starts at ~0.3 s, so the restart lands in a flowing state.
common=(--set numerics.cells_across=40 --set output.diagnostics_interval=0.1
        --set output.snapshot_interval=0.3 --set output.frame_interval=0.3)
T=0.6 T2=1.2

"$drumseg" run "$cfg" --out "$work/once" "${common[@]}" --set run.end_time=$T2 > "$work/once.log"
"$drumseg" run "$cfg" --out "$work/split" "${common[@]}" --set run.end_time=$T > "$work/split1.log"
grep -q '"status": "finished"' "$work/split/summary.json"
# A killed run can leave a cut-off last row (stdio buffers): the restart drops it.
printf '7' >> "$work/split/steps.csv"
printf '0.6' >> "$work/split/timeseries.csv"
# An end before the checkpoint is refused.
"$drumseg" run --restart "$work/split" --set run.end_time=0.3 > "$work/early.log" 2>&1 && st=0 || st=$?
[ $st -eq 2 ] && grep -q "before the checkpoint" "$work/early.log" || { echo "early end: status $st"; exit 1; }
# The fresh run's --set options may be given again (the same values: accepted).
"$drumseg" run --restart "$work/split" "${common[@]}" --set run.end_time=$T2 > "$work/split2.log"
grep -q "restart from .*t = 0.6 s" "$work/split2.log"
# The continued run keeps its name (the config's, not the folder's).
grep -q '"config": "triangle_fill70_small50"' "$work/split/summary.json"
# Its summary lists both sessions: 0 → T and T → 2T, this binary, steps adding up.
/usr/bin/python3 - "$work/split/summary.json" "$work/once/summary.json" "$("$drumseg" --version)" $T $T2 <<'PY' \
  || { cat "$work/split/summary.json"; exit 1; }
import json, sys
split, once = (json.load(open(f)) for f in sys.argv[1:3])
banner, T, T2 = sys.argv[3], float(sys.argv[4]), float(sys.argv[5])
s = split["sessions"]
assert len(s) == 2 and len(once["sessions"]) == 1, s
assert [(r["t_from_s"], r["t_to_s"]) for r in s] == [(0, T), (T, T2)], s
assert s[0]["steps"] > 0 and s[1]["steps"] > 0 and s[0]["steps"] + s[1]["steps"] == split["steps"] == once["steps"], s
assert abs(s[0]["wall_s"] + s[1]["wall_s"] - split["wall_s"]) < 1e-6 * split["wall_s"] + 1e-9, s
for r in s:
    assert r["git_hash"] == split["git_hash"] and r["git_hash"] in banner, (r, banner)
    assert r["backend"] == split["backend"] and r["threads"] == split["threads"], r
PY

# Other keys than run.end_time, run.check_tolerance, output.checkpoint_interval
# and output.movie may be given on restart only with the run's own values;
# the refusal names the run's value (after the colon here).
for bad in drum.fill=0.5:0.7 output.diagnostics_interval=0.2:0.1; do
  "$drumseg" run --restart "$work/split" "${common[@]}" --set ${bad%:*} > "$work/bad.log" 2>&1 && st=0 || st=$?
  [ $st -eq 2 ] && grep -q "${bad%%=*}: on --restart only" "$work/bad.log" \
    && grep -q "the run's own value, ${bad#*:}, is accepted" "$work/bad.log" \
    || { echo "bad override ${bad%:*}: status $st"; cat "$work/bad.log"; exit 1; }
done

# SIGKILL after a checkpoint (one per step: output.checkpoint_interval tiny), then restart.
stop_after_checkpoint() {  # $1 folder, $2 signal; prints the exit status of the run
  local dir=$1 sig=$2
  "$drumseg" run "$cfg" --out "$dir" "${common[@]}" --set run.end_time=$T2 \
    --set output.checkpoint_interval=1e-6 > "$dir.log" 2>&1 &
  local pid=$!
  for _ in $(seq 1 600); do
    # past the first few steps and with a checkpoint on disk
    if [ -f "$dir/checkpoint.h5" ] && [ "$(wc -l < "$dir/steps.csv" 2>/dev/null || echo 0)" -gt 30 ]; then break; fi
    sleep 0.05
  done
  kill -s "$sig" $pid
  wait $pid && echo 0 || echo $?
}
st=$(stop_after_checkpoint "$work/killed" KILL)
[ "$st" -eq 137 ] || { echo "the SIGKILL run ended with status $st (finished before the kill?)"; exit 1; }
"$drumseg" run --restart "$work/killed" > "$work/killed2.log"
grep -q "restart from" "$work/killed2.log"

st=$(stop_after_checkpoint "$work/term" TERM)
[ "$st" -eq 143 ] || { echo "the SIGTERM run ended with status $st"; cat "$work/term.log"; exit 1; }
grep -q '"status": "interrupted"' "$work/term/summary.json"
grep -q "continue with: drumseg run --restart" "$work/term.log"
"$drumseg" run --restart "$work/term" > "$work/term2.log"

for other in split killed term; do
  for d in phase_fraction velocity_x velocity_z pressure core_marker viscous_velocity_x viscous_velocity_z; do
    h5diff "$work/once/checkpoint.h5" "$work/$other/checkpoint.h5" "/$d" "/$d" \
      || { echo "$other: /$d differs from the run in one go"; exit 1; }
  done
  for a in time step; do
    [ "$(h5dump -a /$a "$work/once/checkpoint.h5" | grep '(0)')" = \
      "$(h5dump -a /$a "$work/$other/checkpoint.h5" | grep '(0)')" ] || { echo "$other: $a differs"; exit 1; }
  done
  cmp "$work/once/timeseries.csv" "$work/$other/timeseries.csv"
  # Sessions follow on from one another (a killed one's ends at its last checkpoint).
  /usr/bin/python3 -c '
import json, sys
j = json.load(open(sys.argv[1])); s = j["sessions"]
assert len(s) >= 2 and s[0]["t_from_s"] == 0 and s[-1]["t_to_s"] == j["t_s"], s
assert all(a["t_to_s"] == b["t_from_s"] for a, b in zip(s, s[1:])) and sum(r["steps"] for r in s) == j["steps"], s
' "$work/$other/summary.json" || { echo "$other: sessions"; cat "$work/$other/summary.json"; exit 1; }
  cmp "$work/once/steps.csv" "$work/$other/steps.csv"
  cmp "$work/once/snapshots.xmf" "$work/$other/snapshots.xmf"
  h5diff "$work/once/snapshot_000004.h5" "$work/$other/snapshot_000004.h5" /fields /fields
  cmp "$work/once/frames/frame_00004.png" "$work/$other/frames/frame_00004.png"
  grep -q '"status": "finished"' "$work/$other/summary.json"
done
[ -f "$work/once/S.png" ] && [ "$(ls "$work/once/frames" | wc -l)" -eq 5 ]

# A checkpoint from before numerics.viscous_link_fraction (and
# run.check_tolerance) existed continues as it ran, without linking: equal to an unlinked run in one go (which differs
# from the linked one, so the comparison can tell).
"$drumseg" run "$cfg" --out "$work/unlinked" "${common[@]}" --set run.end_time=$T2 \
  --set numerics.viscous_link_fraction=0 > "$work/unlinked.log"
"$drumseg" run "$cfg" --out "$work/old" "${common[@]}" --set run.end_time=$T \
  --set numerics.viscous_link_fraction=0 > "$work/old1.log"
/usr/bin/python3 - "$work/old/checkpoint.h5" <<'PY'
import sys, h5py, numpy as np
with h5py.File(sys.argv[1], "r+") as f:
    text = f.attrs["config"]
    text = text.decode() if isinstance(text, bytes) else str(text)
    lines = [l for l in text.splitlines()
             if not l.startswith("viscous_link_fraction") and not l.startswith("check_tolerance")]
    assert len(lines) == len(text.splitlines()) - 2, "no viscous_link_fraction/check_tolerance line to remove"
    del f.attrs["config"]
    del f.attrs["sessions"]  # nor were the sessions kept
    f.attrs.create("config", np.bytes_("\n".join(lines).encode() + b"\n"))
PY
# Its linking may be given as it ran (0), not otherwise.
"$drumseg" run --restart "$work/old" --set numerics.viscous_link_fraction=0.5 > "$work/old_bad.log" 2>&1 && st=0 || st=$?
[ $st -eq 2 ] && grep -q "viscous_link_fraction: on --restart only" "$work/old_bad.log" \
  && grep -q "the run's own value, 0.0, is accepted" "$work/old_bad.log" \
  || { echo "old checkpoint, link 0.5: status $st"; cat "$work/old_bad.log"; exit 1; }
"$drumseg" run --restart "$work/old" --set run.end_time=$T2 > "$work/old2.log"
grep -q "predates numerics.viscous_link_fraction" "$work/old2.log" || { cat "$work/old2.log"; exit 1; }
# Its part before the checkpoint is one session, by the checkpoint's binary, backend and threads unknown.
/usr/bin/python3 - "$work/old/summary.json" $T $T2 <<'PY' || { cat "$work/old/summary.json"; exit 1; }
import json, sys
j, T, T2 = json.load(open(sys.argv[1])), float(sys.argv[2]), float(sys.argv[3])
s = j["sessions"]
assert len(s) == 2 and s[0]["backend"] is None and s[0]["threads"] is None, s
assert s[0]["git_hash"] == j["git_hash"] and (s[0]["t_from_s"], s[0]["t_to_s"], s[1]["t_to_s"]) == (0, T, T2), s
assert s[1]["backend"] == j["backend"] and s[0]["steps"] + s[1]["steps"] == j["steps"], s
PY
# ... and, from before run.check_tolerance, keeps the checks at the 1e-10 it ran with.
grep -q "predates run.check_tolerance; continuing with the checks at 1e-10" "$work/old2.log" &&
  grep -q "^check_tolerance = 1e-10 " "$work/old/config.toml" || { cat "$work/old2.log"; exit 1; }
for d in phase_fraction velocity_x velocity_z; do
  h5diff "$work/unlinked/checkpoint.h5" "$work/old/checkpoint.h5" "/$d" "/$d" \
    || { echo "old checkpoint: /$d differs from the unlinked run"; exit 1; }
done
if h5diff -q "$work/once/checkpoint.h5" "$work/unlinked/checkpoint.h5" /velocity_x /velocity_x; then
  echo "linked and unlinked runs are identical: the old-checkpoint check proves nothing"; exit 1
fi
"$drumseg" run --restart "$work/old" --set run.end_time=$T2 --set numerics.viscous_link_fraction=0 \
  > "$work/old3.log" || { echo "old checkpoint, link 0 (as it ran) refused"; cat "$work/old3.log"; exit 1; }
# A checkpoint from before numerics.transport_scheme continues with the
# first-order transport it ran with.
"$drumseg" run "$cfg" --out "$work/old_tr" "${common[@]}" --set run.end_time=$T \
  --set numerics.transport_scheme='"first_order"' > "$work/old_tr1.log"
/usr/bin/python3 - "$work/old_tr/checkpoint.h5" <<'PY'
import sys, h5py, numpy as np
with h5py.File(sys.argv[1], "r+") as f:
    text = f.attrs["config"]
    text = text.decode() if isinstance(text, bytes) else str(text)
    lines = [l for l in text.splitlines() if not l.startswith("transport_scheme")]
    assert len(lines) == len(text.splitlines()) - 1, "no transport_scheme line to remove"
    del f.attrs["config"]
    f.attrs.create("config", np.bytes_("\n".join(lines).encode() + b"\n"))
PY
"$drumseg" run --restart "$work/old_tr" --set run.end_time=$T2 > "$work/old_tr2.log"
grep -q "predates numerics.transport_scheme; continuing with the first-order transport" "$work/old_tr2.log" &&
  grep -q '^transport_scheme = "first_order"' "$work/old_tr/config.toml" || { cat "$work/old_tr2.log"; exit 1; }

# A fresh run into a folder holding a finished run replaces that run's files
# (none of its later snapshots or frames stay behind) and nothing else.
cp -r "$work/once" "$work/reuse" && echo keep > "$work/reuse/notes.txt"
"$drumseg" run "$cfg" --out "$work/reuse" "${common[@]}" --set run.end_time=0.3 > "$work/reuse.log"
grep -q "deleted .* files of the earlier run (finished)" "$work/reuse.log"
[ -f "$work/reuse/snapshot_000001.h5" ] && [ ! -e "$work/reuse/snapshot_000002.h5" ] &&
  [ ! -e "$work/reuse/snapshot_000004.xmf" ] && [ -f "$work/reuse/frames/frame_00001.png" ] &&
  [ ! -e "$work/reuse/frames/frame_00002.png" ] && [ -f "$work/reuse/notes.txt" ] ||
  { echo "reuse: stale or missing files"; ls -R "$work/reuse"; exit 1; }
grep -q '"t_s": 0.3,' "$work/reuse/summary.json"
# One holding an unfinished run (a checkpoint to continue) is refused and left
# as it was; --overwrite starts afresh.
cp -r "$work/once" "$work/unfinished"
sed -i 's/"status": "finished"/"status": "interrupted"/' "$work/unfinished/summary.json"
"$drumseg" run "$cfg" --out "$work/unfinished" "${common[@]}" --set run.end_time=0.3 > "$work/unfinished.log" 2>&1 && st=0 || st=$?
[ $st -eq 2 ] && grep -q "holds an unfinished run (interrupted, checkpoint at t = 1.2 s" "$work/unfinished.log" ||
  { echo "unfinished: status $st"; cat "$work/unfinished.log"; exit 1; }
cmp "$work/once/checkpoint.h5" "$work/unfinished/checkpoint.h5"
[ -f "$work/unfinished/snapshot_000004.h5" ]
"$drumseg" run "$cfg" --out "$work/unfinished" "${common[@]}" --set run.end_time=0.3 --overwrite \
  > "$work/overwrite.log"
grep -q '"status": "finished"' "$work/unfinished/summary.json" && [ ! -e "$work/unfinished/snapshot_000004.h5" ]
# Over a failed run: its failure state goes too.
"$drumseg" run "$cfg" --out "$work/failed" "${common[@]}" --set run.check_tolerance=1e-17 > "$work/failed.log" 2>&1 && st=0 || st=$?
[ $st -eq 1 ] && [ -f "$work/failed/failure.h5" ] || { echo "failed run: status $st"; cat "$work/failed.log"; exit 1; }
"$drumseg" run "$cfg" --out "$work/failed" "${common[@]}" --set run.end_time=0.3 > "$work/failed2.log"
grep -q "deleted .* files of the earlier run (failed)" "$work/failed2.log" && [ ! -e "$work/failed/failure.h5" ] ||
  { echo "over a failed run: failure.h5 kept"; cat "$work/failed2.log"; exit 1; }
# A folder with no earlier run in it: nothing of the user's is deleted (a
# drum run writes no profile.csv, so the user's stays).
mkdir -p "$work/plain" && echo mine > "$work/plain/profile.csv"
"$drumseg" run "$cfg" --out "$work/plain" "${common[@]}" --set run.end_time=0.1 > "$work/plain.log"
[ "$(cat "$work/plain/profile.csv")" = mine ] && ! grep -q "deleted" "$work/plain.log"
# A run writing into a folder locks it: a second run there is refused
# (--overwrite and --restart too) while it goes, and can go once it has ended.
"$drumseg" run "$cfg" --out "$work/live" "${common[@]}" --set run.end_time=30 \
  --set output.checkpoint_interval=1e-6 > "$work/live.log" 2>&1 &
live=$!
wait_until test -f "$work/live/checkpoint.h5"
for extra in "" "--overwrite"; do
  "$drumseg" run "$cfg" --out "$work/live" "${common[@]}" --set run.end_time=0.3 $extra > "$work/live2.log" 2>&1 && st=0 || st=$?
  [ $st -eq 2 ] && grep -q "a drumseg run (pid $live) is working in it now" "$work/live2.log" ||
    { echo "run into a live folder ($extra): status $st"; cat "$work/live2.log"; kill $live; exit 1; }
done
"$drumseg" run --restart "$work/live" > "$work/live3.log" 2>&1 && st=0 || st=$?
[ $st -eq 2 ] && grep -q "is working in it now" "$work/live3.log" ||
  { echo "restart of a live folder: status $st"; cat "$work/live3.log"; kill $live; exit 1; }
kill -TERM $live
wait $live && st=0 || st=$?
[ $st -eq 143 ] || { echo "live run ended with $st"; cat "$work/live.log"; exit 1; }
# (run.end_time 0 is refused for being before the checkpoint: a check made
# after the lock was taken)
"$drumseg" run --restart "$work/live" --set run.end_time=0 > "$work/live4.log" 2>&1 && st=0 || st=$?
[ $st -eq 2 ] && grep -q "before the checkpoint" "$work/live4.log" ||
  { echo "restart after the live run ended: status $st"; cat "$work/live4.log"; exit 1; }
# What a solver carries from step to step is part of the checkpoint: with it
# a run restarted at T gives the fields of the run in one go, bit for bit
# (without it restored they differ). memory_restart NAME DATASET SETTINGS…:
# the checkpoint at T holds DATASET, and the two runs' end it alike.
memory_restart() {
  local name=$1 dataset=$2; shift 2
  "$drumseg" run "$cfg" --out "$work/${name}_once" "${common[@]}" "$@" --set run.end_time=$T2 > "$work/${name}_once.log"
  "$drumseg" run "$cfg" --out "$work/${name}_split" "${common[@]}" "$@" --set run.end_time=$T > "$work/${name}1.log"
  h5ls "$work/${name}_split/checkpoint.h5" | grep -q "^$dataset " ||
    { echo "$name: no $dataset in the checkpoint"; exit 1; }
  "$drumseg" run --restart "$work/${name}_split" --set run.end_time=$T2 > "$work/${name}2.log"
  for d in phase_fraction velocity_x velocity_z pressure core_marker viscous_velocity_x viscous_velocity_z \
           "$dataset"; do
    h5diff "$work/${name}_once/checkpoint.h5" "$work/${name}_split/checkpoint.h5" "/$d" "/$d" \
      || { echo "$name: /$d differs from the run in one go"; exit 1; }
  done
  cmp "$work/${name}_once/steps.csv" "$work/${name}_split/steps.csv"
}
# The deflated viscous CG's space W (without the interface solve, which takes
# out the slow modes the deflation would keep here); the extrapolated viscous
# guess's solution of the step before the checkpoint's, and that step's dt.
memory_restart defl deflation_u --set numerics.viscous_deflation=16 \
  --set numerics.viscous_interface_solve='"off"'
memory_restart extr previous_viscous_velocity_x --set numerics.viscous_initial_guess='"extrapolated"'
# The finer transport grid's phases (numerics.transport_refinement = 2),
# which differ from the unrefined run's (so the comparisons can tell).
memory_restart fine refined_phase_fraction --set numerics.transport_refinement=2
if h5diff -q "$work/once/checkpoint.h5" "$work/fine_once/checkpoint.h5" /phase_fraction /phase_fraction; then
  echo "the refined transport's run equals the unrefined one: the check proves nothing"; exit 1
fi
# A checkpoint without the fine state (removed here) continues from the flow
# grid's phases and says so.
"$drumseg" run "$cfg" --out "$work/fine_lost" "${common[@]}" --set run.end_time=$T \
  --set numerics.transport_refinement=2 > "$work/fine_lost1.log"
/usr/bin/python3 - "$work/fine_lost/checkpoint.h5" <<'PY'
import sys, h5py
with h5py.File(sys.argv[1], "r+") as f:
    del f["refined_phase_fraction"], f["refined_core_marker"]
    del f.attrs["refined_ratio"]
PY
"$drumseg" run --restart "$work/fine_lost" --set run.end_time=$T2 > "$work/fine_lost2.log"
grep -q "transport grid is not that of numerics.transport_refinement = 2; its cells start from the flow grid's phases" \
  "$work/fine_lost2.log" || { cat "$work/fine_lost2.log"; exit 1; }
grep -q '"status": "finished"' "$work/fine_lost/summary.json"
echo "restart: OK (T = $T s + restart to $T2 s, SIGKILL and SIGTERM restarts, the deflated CG's, the extrapolated guess's and the finer transport grid's too: identical to one run; reused folders)"
