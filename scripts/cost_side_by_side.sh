#!/usr/bin/env bash
# Measures a job's cost with an old and the current binary, one after the other on the same
# (idle) machine, and appends one line per binary to results/cost_side_by_side.csv.
# Usage: scripts/cost_side_by_side.sh OLD_COMMIT JOB_NAME -- REPRODUCE_ARGS...
#   e.g. scripts/cost_side_by_side.sh 02f4f4d main --            (the README's main job)
#        scripts/cost_side_by_side.sh 02f4f4d quick -- --profile quick
# The old commit is built in a worktree under /tmp (its own target directory); each run writes
# into a scratch directory with --fresh. CPU-seconds are user + system time of the process
# (GNU time); the yardstick is numpy's dense M^pi (benches/numpy_exact.py) when numpy is there.
# The committed lines of results/cost_side_by_side.csv were measured by hand with these commands
# (the quick lines are medians of three alternating runs, the main lines one pair each).
set -euo pipefail
cd "$(dirname "$0")/.."
old="$1"; job="$2"; shift 3
out=results/cost_side_by_side.csv
wt="/tmp/urlab-old-$old"
[ -d "$wt" ] || git worktree add --detach "$wt" "$old" >/dev/null
(cd "$wt" && cargo build --release --target-dir "$wt/target" >/dev/null)
cargo build --release >/dev/null
yard=$(OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 "${PYTHON:-python3}" benches/numpy_exact.py 2>/dev/null | grep "successor_measure/gamma=0.9:" | grep -o "[0-9.]* ms" || true)
[ -f "$out" ] || echo "job,binary,commit,wall_s,cpu_s,cores,numpy_yardstick,runs" > "$out"
for which in old new; do
  if [ "$which" = old ]; then bin="$wt/target/release/urlab"; commit=$(git rev-parse --short "$old"); dir="$wt";
  else bin="$PWD/target/release/urlab"; commit=$(git rev-parse --short HEAD); dir="$PWD"; fi
  scratch=$(mktemp -d)
  (cd "$dir" && /usr/bin/time -o "$scratch.time" -f "%e %U %S" "$bin" reproduce --fresh --out "$scratch" "$@" >"$scratch.log" 2>&1)
  grep -h "records equal\|not compared" "$scratch.log" || true
  read -r wall user sys <"$scratch.time"
  cpu=$(python3 -c "print(round($user + $sys, 1))")
  echo "$job,$which,$commit,$wall,$cpu,$(nproc),${yard:-},1" >> "$out"
  # KEEP_COST=FILE keeps the new binary's cost.csv (results/cost_main_job.csv for the main job).
  if [ "$which" = new ] && [ -n "${KEEP_COST:-}" ]; then cp "$scratch/cost.csv" "$KEEP_COST"; fi
  echo "$job $which ($commit): wall $wall s, CPU $cpu s"
  rm -rf "$scratch" "$scratch.time" "$scratch.log"
done
