#!/usr/bin/env bash
# The benchmark runs behind BENCHMARKS.md, in the order they were run (2 cores: about 1.5 hours for these subsets).
# Needs ../shared and the bench extra: pip install -e ".[bench]". Templates are cached in results/cache.
set -euo pipefail
cd "$(dirname "$0")/.."
B="python scripts/benchmark.py --target-vertices 2000"
$B --dataset tosca --every 4 --gmds                   # E2 TOSCA, PGSE and GMDS     -> results/e2_tosca.json
$B --dataset scape --every 6                          # E2 SCAPE                    -> results/e2_scape.json
$B --dataset e1 --every 3 --gmds --dense-samples 0 --no-features # E1 T_e, PGSE and GMDS       -> results/e1.json
$B --dataset e4 --every 2 --gmds                      # E4 michael -> SCAPE mesh000 -> results/e4.json
$B --dataset e3 --every 23 --dense-samples 0          # E3 data resolution          -> results/e3.json
$B --dataset e5 --every 23 --dense-samples 0          # E5 holes                    -> results/e5.json
python scripts/bench_labelling.py --meshes 12         # labelling throughput        -> results/bench_labelling.json
python scripts/report.py results/e1.json results/e2_tosca.json results/e2_scape.json results/e3.json results/e4.json \
    results/e5.json --out BENCHMARKS.md
