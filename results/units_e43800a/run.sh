#!/usr/bin/env bash
# The units' second opinion (benchmark.py --units-check) on every row of E2 SCAPE, E2 TOSCA, E4, E5,
# E6, E7 at e43800a (default settings; each row's own answer is the default's), from a worktree:
#   git worktree add ../run_e43800a e43800a   (copy the built .so files into it)
#   nohup bash results/units_e43800a/run.sh > results/units_e43800a/run.log 2>&1 &
set -euo pipefail
cd "$(dirname "$0")/../.."
MAIN=$PWD
. "$MAIN/.venv/bin/activate"
OUT=$MAIN/results/units_e43800a
cd ../run_e43800a
export PYTHONPATH="$PWD" OMP_NUM_THREADS=1
B="python scripts/benchmark.py --target-vertices 2000 --resume --cache-dir $MAIN/results/cache --dense-samples 0 --units-check"
( $B --dataset e5 --holes 0.01,0.03,0.05 --every 2 --offset 0 --out $OUT/e5.json
  $B --dataset e6 --out $OUT/e6.json
  $B --dataset scape --every 2 --offset 0 --out $OUT/e2_scape.json
  $B --dataset tosca --every 2 --offset 0 --out $OUT/e2_tosca.json ) > $OUT/stream_a.log 2>&1 &
( $B --dataset e5 --holes 0.01,0.03,0.05 --every 2 --offset 1 --out $OUT/e5_b.json
  $B --dataset e7 --resolutions 1000,2000,4000 --out $OUT/e7.json
  $B --dataset e4 --out $OUT/e4.json
  $B --dataset scape --every 2 --offset 1 --out $OUT/e2_scape_b.json
  $B --dataset tosca --every 2 --offset 1 --out $OUT/e2_tosca_b.json ) > $OUT/stream_b.log 2>&1 &
wait
echo "units check at e43800a done: $OUT"
