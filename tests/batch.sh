#!/usr/bin/env bash
# `drumseg batch`: a 4-case sweep on a tiny grid with one case made to fail
# (a file stands where its run must create its frames folder, so its run
# stops with an error) ends with 3 finished and 1 failed (reason in
# summary.csv) and a non-zero exit; a rerun
# skips the finished cases; --list and --case agree with the folders;
# a longer run.end_time continues finished cases, any other change of the
# sweep stops it until --rerun-changed;
# mpirun -n 2 (when this build has MPI) gives the same summary as --jobs 2;
# an invalid case stops the sweep before anything runs; a second batch into
# the folder of a running one is refused.
# Usage: batch.sh DRUMSEG SOURCE_DIR WORK_DIR
set -euo pipefail
drumseg=$1 src=$(cd "$2" && pwd) work=$3
source "$src/tests/lib.sh"  # stops what runs in the background on exit; wait_until
rm -rf "$work" && mkdir -p "$work"
cat > "$work/sweep.toml" <<TOML
base = "$src/configs/triangle_fill70_small50.toml"
[set]
numerics.cells_across = 16
run.end_time = 0.3
output.snapshot_interval = 0.1
output.frame_interval = 0.1
[sweep]
drum.fill = [0.5, 0.6, 0.7]
[[case]]
name = "broken"
drum.fill = 0.65
TOML
mkdir -p "$work/a/broken" && touch "$work/a/broken/frames"

# Runs the sweep into $work/a (log $1), sets st to its exit status, prints its wall time ($2).
timed_batch() {
  local t0 t1
  t0=$(date +%s.%N)
  OMP_NUM_THREADS=2 "$drumseg" batch "$work/sweep.toml" --out "$work/a" --jobs 2 > "$work/$1" 2>&1 && st=0 || st=$?
  t1=$(date +%s.%N)
  echo "$2 took $(echo "$t1 - $t0" | bc) s"
}

timed_batch a.log "first batch"
[ $st -eq 1 ] || { echo "first batch: status $st, expected 1"; cat "$work/a.log"; exit 1; }
csv="$work/a/summary.csv"
[ "$(grep -c ',finished,' "$csv")" -eq 3 ] || { cat "$csv"; exit 1; }
grep -q '^broken,.*,failed,".*Not a directory.*frames' "$csv" || { cat "$csv"; exit 1; }
grep -q "not finished: broken" "$work/a.log"
for f in S_vs_drum.fill.png contact_sheet.png; do [ -s "$work/a/$f" ] || { echo "missing $f"; exit 1; }; done
# S of every finished case is a number in [0, 1].
# (columns: case, drum.fill, status, reason, S, ...)
[ "$(awk -F, 'NR > 1 && $3 == "finished" && $5 >= 0 && $5 <= 1 && $5 != "" { n++ } END { print n + 0 }' "$csv")" -eq 3 ] \
  || { echo "S of the finished cases not in [0, 1]"; cat "$csv"; exit 1; }

# Rerun: the three finished cases are skipped; the failed one is rerun from
# scratch (its folder cleared, the blocking file with it), so it now finishes.
timed_batch a2.log "rerun (3 cases skipped)"
[ $st -eq 0 ] && [ "$(grep -c 'finished before, skipped' "$work/a2.log")" -eq 3 ] \
  || { echo "rerun: status $st"; cat "$work/a2.log"; exit 1; }
grep -q "start broken" "$work/a2.log" && ! grep -q "start fill" "$work/a2.log"
[ "$(grep -c ',finished,' "$csv")" -eq 4 ]

# A sweep changed after its cases ran (on a copy of the folder). A longer
# run.end_time continues the finished cases from their checkpoints.
cp -r "$work/a" "$work/e"
sed 's/run.end_time = 0.3/run.end_time = 0.4/' "$work/sweep.toml" > "$work/longer.toml"
OMP_NUM_THREADS=2 "$drumseg" batch "$work/longer.toml" --out "$work/e" --jobs 2 > "$work/e1.log" 2>&1 \
  || { echo "longer sweep failed"; cat "$work/e1.log"; exit 1; }
[ "$(grep -c '\] continue ' "$work/e1.log")" -eq 4 ] && [ "$(grep -l '"t_s": 0.4,' "$work"/e/*/summary.json | wc -l)" -eq 4 ] \
  || { echo "longer sweep: not 4 cases continued to 0.4 s"; cat "$work/e1.log"; exit 1; }
# Any other change stops the batch before anything runs, naming every case
# and key; --rerun-changed deletes those cases and runs them afresh.
sed 's/cells_across = 16/cells_across = 18/' "$work/longer.toml" > "$work/finer.toml"
OMP_NUM_THREADS=2 "$drumseg" batch "$work/finer.toml" --out "$work/e" --jobs 2 > "$work/e2.log" 2>&1 && st=0 || st=$?
[ $st -eq 2 ] && [ "$(grep -c 'numerics.cells_across 16 -> 18' "$work/e2.log")" -eq 4 ] &&
  grep -q "nothing was run: add --rerun-changed" "$work/e2.log" &&
  [ "$(grep -l '"cells_across": 16,' "$work"/e/*/summary.json | wc -l)" -eq 4 ] \
  || { echo "changed sweep: status $st"; cat "$work/e2.log"; exit 1; }
OMP_NUM_THREADS=2 "$drumseg" batch "$work/finer.toml" --out "$work/e" --jobs 2 --rerun-changed \
  > "$work/e3.log" 2>&1 || { echo "--rerun-changed failed"; cat "$work/e3.log"; exit 1; }
[ "$(grep -c 'deleted: runs afresh' "$work/e3.log")" -eq 4 ] && [ "$(grep -c '\] start ' "$work/e3.log")" -eq 4 ] &&
  [ "$(grep -l '"cells_across": 18,' "$work"/e/*/summary.json | wc -l)" -eq 4 ] \
  || { echo "--rerun-changed: not 4 cases rerun at 18 cells"; cat "$work/e3.log"; exit 1; }
# An end before where the cases got counts as a change.
sed 's/run.end_time = 0.4/run.end_time = 0.2/' "$work/finer.toml" > "$work/shorter.toml"
"$drumseg" batch "$work/shorter.toml" --out "$work/e" > "$work/e4.log" 2>&1 && st=0 || st=$?
[ $st -eq 2 ] && grep -q "run.end_time 0.4 -> 0.2 (before its t = 0.4 s)" "$work/e4.log" \
  || { echo "shorter sweep: status $st"; cat "$work/e4.log"; exit 1; }

# --list names the folders; --case K runs exactly the K-th.
"$drumseg" batch "$work/sweep.toml" --out "$work/a" --list > "$work/list.txt"
[ "$(wc -l < "$work/list.txt")" -eq 4 ]
while read -r k dir rest; do
  [ -d "$dir" ] || { echo "--list names $dir, which the batch did not make"; exit 1; }
done < "$work/list.txt"
read -r k dir rest < <(sed -n 2p "$work/list.txt")
OMP_NUM_THREADS=1 "$drumseg" batch "$work/sweep.toml" --out "$work/b" --case "$k" > "$work/b.log"
[ "$(ls "$work/b")" = "$(basename "$dir")" ] || { echo "--case $k made: $(ls "$work/b")"; exit 1; }
grep -q '"status": "finished"' "$work/b/$(basename "$dir")/summary.json"

# MPI: the same cases over 2 ranks give the same values.
if command -v mpirun > /dev/null && "$drumseg" --version | grep -q "batch: MPI"; then
  OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1 \
    mpirun -n 2 --oversubscribe --bind-to none "$drumseg" batch "$work/sweep.toml" --out "$work/m" \
    > "$work/m.log" 2>&1 || { echo "mpirun -n 2 batch failed"; cat "$work/m.log"; exit 1; }
  # every column but the wall times: case, fill, status, reason, S, core area,
  # peak speed, surface angle, t_s, steps
  diff <(cut -d, -f1-10 "$work/a/summary.csv") <(cut -d, -f1-10 "$work/m/summary.csv") \
    || { echo "mpirun -n 2 differs from --jobs 2"; cat "$work/m.log"; exit 1; }
  grep -q "rank 1\] start" "$work/m.log" && grep -q "rank 0\] start" "$work/m.log" \
    || { echo "mpirun -n 2: not both ranks ran cases"; cat "$work/m.log"; exit 1; }
  echo "mpirun -n 2: same summary as --jobs 2, cases on both ranks"
else
  echo "no MPI in this build: mpirun check skipped"
fi

# An invalid case stops the sweep before anything runs, naming the case.
sed 's/fill = \[0.5, 0.6, 0.7\]/fill = [0.5, 1.5]/' "$work/sweep.toml" > "$work/bad.toml"
"$drumseg" batch "$work/bad.toml" --out "$work/c" > "$work/c.log" 2>&1 && st=0 || st=$?
[ $st -eq 2 ] && grep -q "case fill_1.5" "$work/c.log" && [ ! -e "$work/c" ] \
  || { echo "invalid sweep: status $st"; cat "$work/c.log"; exit 1; }
# The shipped sweeps expand to valid cases (--list validates every case first).
for f in "$src"/configs/sweeps/*.toml; do
  "$drumseg" batch "$f" --out "$work/list_only" --list > "$work/sweep_list.txt" \
    || { echo "$f: invalid"; exit 1; }
  [ "$(wc -l < "$work/sweep_list.txt")" -ge 2 ] || { echo "$f: fewer than 2 cases"; exit 1; }
done
[ ! -e "$work/list_only" ]

# A case folder that a run started by hand is writing into (its lock): the
# batch leaves it alone, says so, and records no failure over that run.
# A one-case sweep file: $1 config, $2 run.end_time, $3 drum.fill (16 cells across).
one_case_sweep() {
  printf 'base = "%s"\n[set]\nnumerics.cells_across = 16\nrun.end_time = %s\n[sweep]\ndrum.fill = [%s]\n' \
    "$src/configs/$1" "$2" "$3"
}
one_case_sweep triangle_fill70_small50.toml 30 0.5 > "$work/busy.toml"
mkdir -p "$work/h"
"$drumseg" run "$src/configs/triangle_fill70_small50.toml" --out "$work/h/fill_0.5" \
  --set numerics.cells_across=16 --set run.end_time=30 --set drum.fill=0.5 > "$work/h.log" 2>&1 &
hand=$!
wait_until grep -q '"status": "running"' "$work/h/fill_0.5/summary.json"
OMP_NUM_THREADS=1 "$drumseg" batch "$work/busy.toml" --out "$work/h" > "$work/h2.log" 2>&1 && st=0 || st=$?
kill -TERM $hand
wait $hand || true
[ $st -eq 1 ] && grep -q "fill_0.5 not run: a drumseg run (pid $hand) is working in it now" "$work/h2.log" &&
  ! grep -q '"status": "failed"' "$work/h/fill_0.5/summary.json" \
  || { echo "batch over a busy case: status $st"; cat "$work/h2.log"; exit 1; }

# One batch per output folder at a time: a second one into the folder of a
# running batch is refused naming its pid; SIGTERM stops the first (143).
sed 's/run.end_time = 0.3/run.end_time = 30/' "$work/sweep.toml" > "$work/long.toml"
OMP_NUM_THREADS=2 "$drumseg" batch "$work/long.toml" --out "$work/l" --jobs 2 > "$work/l1.log" 2>&1 &
first=$!
wait_until grep -q "\] start " "$work/l1.log"
"$drumseg" batch "$work/long.toml" --out "$work/l" > "$work/l2.log" 2>&1 && st=0 || st=$?
kill -TERM $first
wait $first && st1=0 || st1=$?
[ $st -eq 2 ] && grep -q "a drumseg batch (pid $first) is working in it now" "$work/l2.log" \
  || { echo "second batch: status $st"; cat "$work/l2.log"; exit 1; }
[ $st1 -eq 143 ] || { echo "first batch ended with $st1"; cat "$work/l1.log"; exit 1; }
# A tridisperse sweep has one S column per species, each the run's own
# S_species value from its summary.json (not a key of the same name elsewhere
# in the file).
one_case_sweep triangle_fill70_tri30-40-30.toml 0.3 0.7 > "$work/tri.toml"
OMP_NUM_THREADS=2 "$drumseg" batch "$work/tri.toml" --out "$work/t" > "$work/t.log" 2>&1 \
  || { echo "tridisperse batch failed"; cat "$work/t.log"; exit 1; }
csv="$work/t/summary.csv"
head -1 "$csv" | grep -q '^case,drum.fill,status,reason,S,S_small,S_medium,S_large,core_area_m2,' \
  || { echo "tridisperse summary.csv header"; cat "$csv"; exit 1; }
json=$(find "$work/t" -mindepth 2 -name summary.json)
for k in small medium large; do
  want=$(grep -o "\"S_species\": {[^}]*}" "$json" | grep -o "\"$k\": [^,}]*" | sed 's/.*: //')
  col=$(head -1 "$csv" | tr , '\n' | grep -nx "S_$k" | cut -d: -f1)
  got=$(sed -n 2p "$csv" | cut -d, -f"$col")
  [ -n "$want" ] && [ "$got" = "$want" ] || { echo "S_$k: csv '$got', summary.json '$want'"; cat "$csv" "$json"; exit 1; }
done

echo "batch: OK"
