#!/usr/bin/env bash
# Wall-clock time of the whole table run per profile, measured from scratch (a fresh output
# directory, so nothing is resumed). Usage: scripts/time_reproduce.sh [quick default paper]
# Prints one line per profile: profile, wall seconds, cores. Not a test: machines are noisy, so
# run it on an otherwise idle machine and report the median of a few runs.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
profiles=("${@:-quick default}")
for p in ${profiles[@]}; do
  out=$(mktemp -d)
  start=$(date +%s.%N)
  ./target/release/urlab reproduce --profile "$p" --out "$out" > "$out/log.txt" 2>&1
  end=$(date +%s.%N)
  printf '%s\t%.1f s\t%s cores\n' "$p" "$(echo "$end - $start" | bc)" "$(nproc)"
  rm -rf "$out"
done
