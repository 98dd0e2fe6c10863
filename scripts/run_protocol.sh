#!/usr/bin/env bash
# The whole protocol (../shared/benchmarks/PROTOCOL.md) and the untuned experiments E6-E8 at one
# commit, default settings, data and templates at 2,000 working vertices, into
# results/protocol_<commit>/ (each JSON written row by row). Needs ../shared. Two streams side by
# side, one thread each (the labels do not depend on the thread count). Templates are cached in
# $PGSE_BENCH_CACHE (default results/cache). With cached templates about an hour on 2 cores.
# Every benchmark runs with --resume: started again at the same commit, it runs only the rows that
# are missing (so a run cut short by a session's end is finished, not restarted).
#
#   nohup bash scripts/run_protocol.sh > results/protocol.log 2>&1 &        # E1-E7
#   nohup bash scripts/run_protocol.sh core > results/protocol.log 2>&1 &   # E2 and E4 only
#   nohup bash scripts/run_protocol.sh untuned > results/untuned.log 2>&1 & # E5 (all 207 rows), E6, E7, E8 only:
#       the experiments of issue 21 that no threshold was tuned on (about 25 minutes); with
#       PGSE_BENCH_ARGS="--hole-fill faired" PGSE_BENCH_OUT=results/faired_<commit>, an option on them
#   nohup bash scripts/run_protocol.sh fast > results/fast.log 2>&1 &       # the fast mode's subset
#   python scripts/report.py ...   # the tables of BENCHMARKS.md from those JSONs
#
# PGSE_BENCH_ARGS adds benchmark.py options to every run (e.g. "--no-isometry-fallback"); the JSONs
# record the settings, and --resume only keeps rows of the same settings; PGSE_BENCH_OUT names the
# output folder (default results/protocol_<commit>).
#
# To keep working while it runs, run it from a worktree of the commit it measures
# (git worktree add ../run_<commit> <commit>; PGSE_BENCH_CACHE=$PWD/results/cache bash ../run_<commit>/scripts/run_protocol.sh):
# the checkout's own package is measured (PYTHONPATH), not the editable install's.
set -euo pipefail
cd "$(dirname "$0")/.."
C=$(git rev-parse --short HEAD)
OUT=${PGSE_BENCH_OUT:-results/protocol_$C}
mkdir -p "$OUT"
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
B="python scripts/benchmark.py --target-vertices 2000 --resume --cache-dir ${PGSE_BENCH_CACHE:-results/cache} ${PGSE_BENCH_ARGS:-}"
export OMP_NUM_THREADS=1
if [ "${1:-}" = fast ]; then  # --fast on E2 SCAPE (all), every 3rd E2 TOSCA pair and E4: into ${OUT}_fast
  OUT=${PGSE_BENCH_OUT:-results/protocol_${C}_fast}
  mkdir -p "$OUT"
  ( $B --fast --dataset scape --every 2 --out "$OUT/e2_scape_a.json"
    $B --fast --dataset tosca --every 3 --out "$OUT/e2_tosca_every3.json" ) > "$OUT/stream_a.log" 2>&1 &
  ( $B --fast --dataset scape --every 2 --offset 1 --out "$OUT/e2_scape_b.json"
    $B --fast --dataset e4 --dense-samples 0 --out "$OUT/e4.json" ) > "$OUT/stream_b.log" 2>&1 &
  wait
  echo "fast subset at $C done: $OUT"
  exit 0
fi
if [ "${1:-}" = untuned ]; then
  ( $B --dataset e5 --holes 0.01,0.03,0.05 --every 2 --offset 0 --dense-samples 0 --out "$OUT/e5.json"
    $B --dataset e6 --dense-samples 0 --out "$OUT/e6.json"
    $B --dataset e8 --dense-samples 0 --every 2 --offset 0 --out "$OUT/e8.json" ) > "$OUT/stream_a.log" 2>&1 &
  ( $B --dataset e5 --holes 0.01,0.03,0.05 --every 2 --offset 1 --dense-samples 0 --out "$OUT/e5_b.json"
    $B --dataset e7 --resolutions 1000,2000,4000 --dense-samples 0 --out "$OUT/e7.json"
    $B --dataset e8 --dense-samples 0 --every 2 --offset 1 --out "$OUT/e8_b.json" ) > "$OUT/stream_b.log" 2>&1 &
  wait
  echo "untuned experiments (E5-E8) at $C done: $OUT"
  exit 0
fi
if [ "${1:-}" = core ]; then
  $B --dataset tosca --out "$OUT/e2_tosca.json" > "$OUT/stream_a.log" 2>&1 &
  ( $B --dataset e4 --dense-samples 0 --out "$OUT/e4.json"
    $B --dataset scape --out "$OUT/e2_scape.json" ) > "$OUT/stream_b.log" 2>&1 &
  wait
  echo "protocol E2 + E4 at $C done: $OUT"
  exit 0
fi
(
  $B --dataset tosca --out "$OUT/e2_tosca.json"
  $B --dataset e3 --every 23 --dense-samples 0 --out "$OUT/e3.json"               # 6 pairs x 3
  $B --dataset e3 --every 23 --offset 11 --dense-samples 0 --out "$OUT/e3_b.json"  # resolutions
  $B --dataset e6 --dense-samples 0 --out "$OUT/e6.json"
  $B --dataset e7 --resolutions 1000,2000,4000 --dense-samples 0 --out "$OUT/e7.json"
  $B --dataset e8 --dense-samples 0 --out "$OUT/e8.json"
  $B --dataset e1 --dense-samples 0 --every 2 --offset 1 --out "$OUT/e1_b.json"   # E1 in two halves,
) > "$OUT/stream_a.log" 2>&1 &                                                     # one per stream
(
  $B --dataset e4 --dense-samples 0 --out "$OUT/e4.json"
  $B --dataset scape --pyfm --out "$OUT/e2_scape.json"
  $B --dataset e5 --holes 0.01,0.03,0.05 --dense-samples 0 --out "$OUT/e5.json"   # all 69 pairs x 3
  $B --dataset e1 --dense-samples 0 --every 2 --offset 0 --out "$OUT/e1.json"
) > "$OUT/stream_b.log" 2>&1 &
wait
echo "protocol at $C done: $OUT"
