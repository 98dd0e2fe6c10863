#!/usr/bin/env bash
# The benchmark runs behind BENCHMARKS.md (subsets of the protocol's pairs; each JSON records its
# commit, settings and duration). Needs ../shared and `pip install -e ".[bench]"`. Run it alone on
# the machine: about 2.5 hours on 2 cores. Templates are cached in results/cache.
# Session 3 (commit a43355b: WKS descriptor, polish, orientation_min 0.7) reran the lines marked
# [a43355b]; the others are from older commits (the paper's unary, no polish; each JSON names its
# commit) and were not rerun.
set -euo pipefail
cd "$(dirname "$0")/.."
B="python scripts/benchmark.py --target-vertices 2000"
$B --dataset tosca --every 2                                      # E2 TOSCA       -> results/e2_tosca.json [a43355b]
$B --dataset tosca --every 4 --gmds --orientation symmetry \
   --out results/e2_tosca_symmetry.json                           # E2 TOSCA, GMDS, symmetry mode
$B --dataset tosca --pairs michael1:michael10,michael5:michael7 --dense-samples 0 \
   --out results/e2_tosca_michael_default.json                    # the 2 pairs "symmetry" changed, default mode
$B --dataset scape --every 3                                      # E2 SCAPE       -> results/e2_scape.json [a43355b]
$B --dataset scape --every 12 --pyfm --dense-samples 0 \
   --out results/e2_scape_pyfm.json                               # E2 SCAPE with pyFM in the same run
$B --dataset e1 --every 3 --gmds --dense-samples 0 --no-features  # E1 T_e         -> results/e1.json
$B --dataset e4                                                   # E4             -> results/e4.json [a43355b]
$B --dataset e4 --every 2 --gmds --out results/e4_gmds.json       # E4 with GMDS
$B --dataset e3 --every 23 --dense-samples 0                      # E3 resolution  -> results/e3.json
$B --dataset e5 --every 23 --dense-samples 0                      # E5 holes       -> results/e5.json
python scripts/bench_matcher.py --quick                           # cost           -> results/bench_matcher.json [a43355b, --quick]
python scripts/bench_labelling.py --meshes 12                     # throughput     -> results/bench_labelling.json
python scripts/bench_labelling.py --meshes 12 --geodesics dijkstra --out results/bench_labelling_dijkstra.json
python scripts/bench_labelling.py --meshes 12 --data-vertices 2000 --out results/bench_labelling_2000.json
python scripts/report.py results/e1.json results/e2_tosca.json results/e2_tosca_symmetry.json results/e2_scape.json results/e2_scape_pyfm.json \
    results/e3.json results/e4.json results/e4_gmds.json results/e5.json --out BENCHMARKS.md \
    --note "results/e2_tosca_symmetry.json=run with orientation='symmetry' (the default at that commit; the JSON records no orientation setting). It changed 2 of these 14 pairs; \`results/e2_tosca_michael_default.json\` reruns those 2 with the default 'search': michael1->michael10 0.1111 and michael5->michael7 0.0494, neither mirrored, so the default has 0 mirrored pairs on these 14 (flip allowed 0.0476, no flip 0.0476)."
