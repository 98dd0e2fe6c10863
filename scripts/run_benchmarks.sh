#!/usr/bin/env bash
# The benchmark runs behind BENCHMARKS.md (subsets of the protocol's pairs; each JSON records its
# commit, settings and duration). Needs ../shared and `pip install -e ".[bench]"`. Run it alone on
# the machine: about 2.5 hours on 2 cores. Templates are cached in results/cache.
# Each JSON records the commit it ran at; the groups below say which code each group measures.
set -euo pipefail
cd "$(dirname "$0")/.."
B="python scripts/benchmark.py --target-vertices 2000"
# --- the current default (commit 08b281b: polish, orientation_min 0.7, anchored restarts; paper's unary)
$B --dataset scape --every 3                                      # E2 SCAPE       -> results/e2_scape.json
$B --dataset e4 --every 2                                         # E4 (10)        -> results/e4.json (f30900a)
$B --dataset e4 --pairs michael8:mesh000,michael10:mesh000,michael12:mesh000 \
   --out results/e4_fallback.json                                 # the 3 E4 pairs f30900a's fallback rule touched
# --- commit a43355b: the same with descriptor="wks" (then the default; now opt-in)
$B --dataset scape --every 3 --descriptor wks --out results/e2_scape_wks.json
$B --dataset tosca --every 2 --descriptor wks --out results/e2_tosca_wks.json
python scripts/bench_matcher.py --quick                           # cost           -> results/bench_matcher.json
# --- older commits (no polish, orientation threshold 0.5, no restarts); the flags they need now
#     to reproduce that code path are not available: rerun them at their commit
$B --dataset tosca --every 2 --out results/e2_tosca_f2bdd9a.json  # E2 TOSCA (27), commit f2bdd9a
$B --dataset scape --every 3 --out results/e2_scape_7ec3a0b.json  # E2 SCAPE (23), commit 7ec3a0b
$B --dataset e4 --out results/e4_7ec3a0b.json                     # E4 (20), commit 7ec3a0b
$B --dataset tosca --every 4 --gmds --orientation symmetry \
   --out results/e2_tosca_symmetry.json                           # E2 TOSCA, GMDS, symmetry mode (0734ef2)
$B --dataset tosca --pairs michael1:michael10,michael5:michael7 --dense-samples 0 \
   --out results/e2_tosca_michael_default.json                    # the 2 pairs "symmetry" changed, default mode
$B --dataset scape --every 12 --pyfm --dense-samples 0 \
   --out results/e2_scape_pyfm.json                               # E2 SCAPE with pyFM in the same run (0b3592b)
$B --dataset e1 --every 3 --gmds --dense-samples 0 --no-features  # E1 T_e         -> results/e1.json (0b3592b)
$B --dataset e4 --every 2 --gmds --out results/e4_gmds.json       # E4 with GMDS (0b3592b)
$B --dataset e3 --every 23 --dense-samples 0                      # E3 resolution  -> results/e3.json (0b3592b)
$B --dataset e5 --every 23 --dense-samples 0                      # E5 holes       -> results/e5.json (0b3592b)
python scripts/bench_labelling.py --meshes 12                     # throughput     -> results/bench_labelling.json (ce3074e)
python scripts/bench_labelling.py --meshes 12 --geodesics dijkstra --out results/bench_labelling_dijkstra.json
python scripts/bench_labelling.py --meshes 12 --data-vertices 2000 --out results/bench_labelling_2000.json
python scripts/report.py results/e2_scape.json results/e4.json results/e4_fallback.json results/e2_tosca_wks.json results/e2_scape_wks.json \
    results/e1.json results/e2_tosca_f2bdd9a.json results/e2_tosca_symmetry.json results/e2_scape_7ec3a0b.json results/e2_scape_pyfm.json \
    results/e3.json results/e4_7ec3a0b.json results/e4_gmds.json results/e5.json --out BENCHMARKS.md \
    --note "results/e2_tosca_wks.json=commit a43355b: descriptor='wks' was the default there (it is opt-in now: \`--descriptor wks\`); polish and the orientation search as now." \
    --note "results/e2_scape_wks.json=commit a43355b: descriptor='wks' was the default there (opt-in now); polish and the orientation search as now." \
    --note "results/e4.json=Commit f30900a, whose orientation fallback (no candidate at 0.7 or more) took a better-oriented but less probable candidate; 08b281b fixed that. It can only change pairs ending under 0.7: michael8, michael10, michael12, rerun in results/e4_fallback.json. The first pairs of this run overlapped with a CI run on the same 2 cores (paused for part of it): its match times are not clean; errors are unaffected. With descriptor='wks' (commit a43355b) the first 3 of these pairs gave 0.74 / 0.71 / 0.67 (run stopped, not kept)." \
    --note "results/e2_tosca_f2bdd9a.json=older code: no polish, orientation threshold 0.5, no anchored restarts (the paper's unary, as now)." \
    --note "results/e2_scape_7ec3a0b.json=older code: no polish, orientation threshold 0.5, no anchored restarts (the paper's unary, as now)." \
    --note "results/e4_7ec3a0b.json=older code: no polish, orientation threshold 0.5, no anchored restarts." \
    --note "results/e1.json=commit 0b3592b: no polish, orientation threshold 0.5 (not rerun with the current default)." \
    --note "results/e2_tosca_symmetry.json=run with orientation='symmetry' (the default at that commit; the JSON records no orientation setting), older code (no polish). It changed 2 of these 14 pairs; \`results/e2_tosca_michael_default.json\` reruns those 2 with the then default 'search': michael1->michael10 0.1111 and michael5->michael7 0.0494, neither mirrored."
