#!/usr/bin/env bash
# The experiments of issue 21 that no threshold was tuned on (default settings, 2,000 working
# vertices), into results/untuned_<commit>/: E6 (the reverse of E4: TOSCA michael0 as the template,
# every SCAPE mesh as the data), E7 (SCAPE mesh000 as the template, TOSCA michael at 1,000 / 2,000 /
# 4,000 working vertices and with 3% of its area cut out) and E5 on all of its SCAPE pairs.
# Needs ../shared. About 3 hours on 2 cores (E5 alone: 69 pairs x 4 variants).
#
#   nohup bash scripts/run_untuned.sh > results/untuned.log 2>&1 &
#   nohup bash scripts/run_untuned.sh e5 > results/untuned.log 2>&1 &   # E5 only, in two halves side by side
set -euo pipefail
cd "$(dirname "$0")/.."
C=$(git rev-parse --short HEAD)
OUT=results/untuned_$C
mkdir -p "$OUT"
B="python scripts/benchmark.py --target-vertices 2000 --dense-samples 0"
export OMP_NUM_THREADS=1
if [ "${1:-}" = "e5" ]; then
  for half in 0 1; do
    $B --dataset e5 --holes 0.01,0.03,0.05 --every 2 --offset $half --out "$OUT/e5_all_$half.json" > "$OUT/e5_$half.log" 2>&1 &
  done
  wait
  echo "E5 at $C done: $OUT"
  exit 0
fi
(
  $B --dataset e6 --out "$OUT/e6.json"
  $B --dataset e7 --resolutions 1000,2000,4000 --out "$OUT/e7.json"
) > "$OUT/stream_a.log" 2>&1 &
(
  $B --dataset e5 --holes 0.01,0.03,0.05 --out "$OUT/e5_all.json"
) > "$OUT/stream_b.log" 2>&1 &
wait
echo "untuned experiments at $C done: $OUT"
