#!/usr/bin/env bash
# The whole protocol (../shared/benchmarks/PROTOCOL.md) at one commit, default settings, data and
# templates at 2,000 working vertices, into results/protocol_<commit>/ (each JSON written as it goes).
# Needs ../shared. Two streams side by side, one thread each (the labels do not depend on the thread
# count); templates are cached in results/cache. About 2 hours on 2 cores, most of it building the
# 95 templates the first time.
#
#   nohup bash scripts/run_protocol.sh > results/protocol.log 2>&1 &
#   nohup bash scripts/run_protocol.sh core > results/protocol.log 2>&1 &   # E2 and E4 only (~70 min)
#   nohup bash scripts/run_protocol.sh precision > results/protocol.log 2>&1 &   # E2 (pyFM beside on SCAPE),
#                                                      # E4, and the 6-pair E3 / E5 subsets (~80 min)
#   python scripts/report.py ...   # the tables of BENCHMARKS.md from those JSONs
set -euo pipefail
cd "$(dirname "$0")/.."
C=$(git rev-parse --short HEAD)
OUT=results/protocol_$C
mkdir -p "$OUT"
B="python scripts/benchmark.py --target-vertices 2000"
export OMP_NUM_THREADS=1
if [ "${1:-}" = core ]; then
  $B --dataset tosca --out "$OUT/e2_tosca.json" > "$OUT/stream_a.log" 2>&1 &
  ( $B --dataset e4 --dense-samples 0 --out "$OUT/e4.json"
    $B --dataset scape --out "$OUT/e2_scape.json" ) > "$OUT/stream_b.log" 2>&1 &
  wait
  echo "protocol E2 + E4 at $C done: $OUT"
  exit 0
fi
if [ "${1:-}" = precision ]; then
  ( $B --dataset tosca --out "$OUT/e2_tosca.json"
    $B --dataset e3 --every 23 --dense-samples 0 --out "$OUT/e3.json" ) > "$OUT/stream_a.log" 2>&1 &
  ( $B --dataset e4 --dense-samples 0 --out "$OUT/e4.json"
    $B --dataset scape --pyfm --out "$OUT/e2_scape.json"
    $B --dataset e5 --every 23 --dense-samples 0 --out "$OUT/e5.json" ) > "$OUT/stream_b.log" 2>&1 &
  wait
  echo "protocol E2 + E4 + E3/E5 subsets at $C done: $OUT"
  exit 0
fi
(
  $B --dataset e4 --dense-samples 0 --out "$OUT/e4.json"
  $B --dataset tosca --out "$OUT/e2_tosca.json"
  $B --dataset e1 --dense-samples 0 --out "$OUT/e1.json"
) > "$OUT/stream_a.log" 2>&1 &
(
  $B --dataset scape --out "$OUT/e2_scape.json"
  $B --dataset e3 --every 23 --dense-samples 0 --out "$OUT/e3.json"              # the 6 pairs of the
  $B --dataset e3 --every 23 --offset 11 --dense-samples 0 --out "$OUT/e3_b.json" # earlier E3 / E5 runs
  $B --dataset e5 --every 23 --dense-samples 0 --out "$OUT/e5.json"
  $B --dataset e5 --every 23 --offset 11 --dense-samples 0 --out "$OUT/e5_b.json"
) > "$OUT/stream_b.log" 2>&1 &
wait
echo "protocol at $C done: $OUT"
