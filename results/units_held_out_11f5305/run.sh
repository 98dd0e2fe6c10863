#!/usr/bin/env bash
# The units' second opinion (benchmark.py --units-check) on every row of E3 (every E2 SCAPE pair, data at
# 4,000 / 2,000 / 1,000 vertices) and E8, held out from the choice of the unit and the line at 11f5305 (default settings; each row's own answer is the default's), from a worktree:
#   git worktree add ../run_11f5305 11f5305   (copy the built .so files into it)
#   nohup bash results/units_held_out_11f5305/run.sh > results/units_held_out_11f5305/run.log 2>&1 &
set -euo pipefail
cd "$(dirname "$0")/../.."
MAIN=$PWD
. "$MAIN/.venv/bin/activate"
OUT=$MAIN/results/units_held_out_11f5305
cd ../run_11f5305
export PYTHONPATH="$PWD" OMP_NUM_THREADS=1
B="python scripts/benchmark.py --target-vertices 2000 --resume --cache-dir $MAIN/results/cache --dense-samples 0 --units-check"
( $B --dataset e3 --resolutions 4000,2000,1000 --every 2 --offset 0 --out $OUT/e3.json
  $B --dataset e8 --every 2 --offset 0 --out $OUT/e8.json ) > $OUT/stream_a.log 2>&1 &
( $B --dataset e3 --resolutions 4000,2000,1000 --every 2 --offset 1 --out $OUT/e3_b.json
  $B --dataset e8 --every 2 --offset 1 --out $OUT/e8_b.json ) > $OUT/stream_b.log 2>&1 &
wait
echo "units check at 11f5305 done: $OUT"
