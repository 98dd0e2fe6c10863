#!/usr/bin/env bash
# The benchmark runs behind BENCHMARKS.md (each JSON records its commit, settings and duration). Needs
# ../shared and `pip install -e ".[bench]"`. Run it alone on the machine: two runs on the same 2 cores
# slow each other by several times. The default since session 8 (turn_search=True) covers all of
# the protocol's E2 and E4 pairs through the groups "the opt-in turn search reworked (session 7)" and
# "session 8" (pooled by report.py; about 3 hours of runs in all); the runs of the earlier default
# (turn search off, `--no-turn-search` now: 13 runs, 200 minutes by their JSONs) cover E1-E5; the whole
# file takes several hours more.
# Each JSON records the commit it ran at; the groups below say which code each group measures.
set -euo pipefail
cd "$(dirname "$0")/.."
B="python scripts/benchmark.py --target-vertices 2000 --no-turn-search"  # the runs up to session 7 (turn search off)
B0="python scripts/benchmark.py --target-vertices 2000"  # at older commits, which have no --no-turn-search
# --- the current default (commit a792cc2: WKS descriptor truncated at 0.2, polish, orientation_min 0.7,
#     anchored restarts); these six took 86 minutes (session 4)
$B --dataset e4                                                   # E4 (20)        -> results/e4.json
$B --dataset scape --every 3                                      # E2 SCAPE (23)  -> results/e2_scape.json
$B --dataset tosca --every 2                                      # E2 TOSCA (27)  -> results/e2_tosca.json
$B --dataset e1 --every 3 --gmds --dense-samples 0 --no-features  # E1 T_e (17)    -> results/e1.json
$B --dataset e3 --every 23 --dense-samples 0                      # E3 resolution  -> results/e3.json
$B --dataset e5 --every 23 --dense-samples 0                      # E5 holes       -> results/e5.json
$B --dataset scape --every 3 --offset 1 --out results/e2_scape_offset1.json  # the next third of SCAPE (commit 7b1ac61, same matcher code)
# --- the rest of the protocol's pairs with the same default (session 5, commit ef9dd26: the matcher code of a792cc2);
#     report.py pools the parts (a.json+b.json+...) into one table per experiment
$B --dataset tosca --every 2 --offset 1 --out results/e2_tosca_offset1.json   # the other TOSCA half (27)
$B --dataset scape --every 3 --offset 2 --out results/e2_scape_offset2.json   # the last SCAPE third (23)
$B --dataset e1 --every 3 --offset 1 --gmds --dense-samples 0 --no-features --out results/e1_offset1.json  # E1, 17 more
$B --dataset e1 --every 3 --offset 2 --gmds --dense-samples 0 --no-features --out results/e1_offset2.json  # E1, the last 16
$B --dataset e3 --every 23 --offset 11 --dense-samples 0 --out results/e3_offset11.json  # E3, 3 more pairs
$B --dataset e5 --every 23 --offset 11 --dense-samples 0 --out results/e5_offset11.json  # E5, 3 more pairs
$B --dataset scape --every 3 --pyfm --dense-samples 0 --out results/e2_scape_pyfm_631fe0f.json  # pyFM beside PGSE, same run (631fe0f)
$B --dataset scape --every 3 --polish "" --dense-samples 0 --out results/e2_scape_nopolish_0a0dd3c.json  # polish off (README cost section)
$B --dataset e4 --polish "" --dense-samples 0 --out results/e4_nopolish_0a0dd3c.json                # polish off
python scripts/bench_matcher.py --quick --out results/bench_matcher_a792cc2.json  # cost (a792cc2, the turn search did not exist)
# --- the opt-in turn search (turn_search=True, session 6, commit 84ca21b: the default's matcher code
#     plus the search); the first SCAPE third, the other mirrored pairs, E4 and every 6th TOSCA pair (about 75 min)
$B --dataset scape --every 3 --turn-search --dense-samples 0 --out results/e2_scape_turn_84ca21b.json
$B --dataset scape --pairs mesh001:mesh002,mesh032:mesh046,mesh069:mesh024,mesh024:mesh048,mesh058:mesh029 --turn-search \
   --dense-samples 0 --out results/e2_scape_turn_mirrored_84ca21b.json
$B --dataset tosca --pairs michael1:michael10,michael11:michael4,michael0:michael2 --turn-search --dense-samples 0 \
   --out results/e2_tosca_turn_mirrored_84ca21b.json
$B --dataset e4 --turn-search --dense-samples 0 --out results/e4_turn_84ca21b.json
$B --dataset tosca --every 6 --turn-search --dense-samples 0 --out results/e2_tosca_turn_every6_84ca21b.json
$B --dataset scape --every 3 --offset 1 --turn-search --dense-samples 0 --out results/e2_scape_offset1_turn_db83f4f.json  # (db83f4f)
# --- the opt-in turn search reworked (session 7, commit 4163042: annulus restart, curvature at time
#     0.001, margin towards the better-oriented side): the pairs the default mirrors and those the
#     session-6 search changed, then held-out sets (E4, the last SCAPE third, every 6th TOSCA pair from the 4th)
T7="python scripts/benchmark.py --target-vertices 2000 --turn-search --dense-samples 0"
$T7 --dataset scape --pairs mesh021:mesh045,mesh025:mesh058,mesh062:mesh026,mesh001:mesh002,mesh032:mesh046,mesh069:mesh024,mesh024:mesh048,mesh058:mesh029,mesh026:mesh008,mesh007:mesh019,mesh059:mesh052,mesh019:mesh035,mesh029:mesh043 \
    --out results/e2_scape_turn_hard_4163042.json
$T7 --dataset tosca --pairs michael1:michael10,michael11:michael4,michael0:michael2 --out results/e2_tosca_turn_mirrored_4163042.json
$T7 --dataset e4 --out results/e4_turn_4163042.json
$T7 --dataset scape --every 3 --offset 2 --out results/e2_scape_offset2_turn_4163042.json
$T7 --dataset tosca --every 6 --offset 3 --out results/e2_tosca_every6_offset3_turn_4163042.json
# commit c4cb9a6 (the answer, when it scores under 0.5, also gets the flip restart) changes only the pairs
# whose answer entered the turn search under 0.5 (info orientation_before_turn; /work/exp/affected.py listed them):
$T7 --dataset scape --pairs mesh026:mesh008,mesh029:mesh043,mesh059:mesh052 --out results/e2_scape_turn_affected_c4cb9a6.json  # (c4cb9a6)
$T7 --dataset tosca --pairs michael0:michael2 --out results/e2_tosca_turn_affected_c4cb9a6.json                              # (c4cb9a6)
# --- session 8 (commit a1f3101: the session-7 turn search with the candidates of a mesh polished as one
#     LBP batch: the same results, about 30% faster): the 77 E2 pairs it had not run on, so that the
#     turn search covers all 143 of the protocol (pooled with the runs above by report.py, `+` and `~`);
#     the default from then on (turn_search=True; the flag, needed at a1f3101, is harmless after it)
T8="python scripts/benchmark.py --target-vertices 2000 --turn-search --dense-samples 0"
$T8 --dataset scape --pairs mesh000:mesh037,mesh003:mesh050,mesh006:mesh057,mesh009:mesh070,mesh012:mesh060,mesh015:mesh054,mesh018:mesh006,mesh028:mesh018,mesh031:mesh015,mesh034:mesh025,mesh037:mesh011,mesh040:mesh018,mesh043:mesh016,mesh046:mesh011,mesh049:mesh040,mesh053:mesh040,mesh056:mesh008,mesh065:mesh033,mesh068:mesh060,mesh004:mesh041,mesh010:mesh064,mesh013:mesh038,mesh016:mesh067,mesh022:mesh027,mesh035:mesh047,mesh038:mesh026,mesh041:mesh027,mesh044:mesh056,mesh047:mesh030,mesh050:mesh055,mesh054:mesh031,mesh057:mesh036,mesh060:mesh014,mesh063:mesh038,mesh066:mesh017 \
    --out results/e2_scape_rest_turn_a1f3101.json
$T8 --dataset tosca --pairs cat0:cat6,cat2:cat6,cat4:cat1,cat6:cat3,cat8:cat7,cat10:cat3,centaur1:centaur4,centaur3:centaur0,centaur5:centaur2,dog1:dog0,dog3:dog6,dog6:dog1,horse5:horse7,horse7:horse15,horse14:horse10,horse17:horse5,michael3:michael1,michael5:michael7,michael7:michael6,michael9:michael13,michael13:michael2,michael15:michael14,michael17:michael14,michael19:michael3,wolf1:wolf2,cat1:cat10,cat5:cat4,cat7:cat1,centaur0:centaur5,centaur2:centaur0,dog0:dog6,dog2:dog0,horse0:horse10,horse6:horse14,horse15:horse10,michael4:michael5,michael6:michael16,michael10:michael17,michael12:michael15,michael16:michael7,michael18:michael4,wolf2:wolf0 \
    --out results/e2_tosca_rest_turn_a1f3101.json
# --- session 9 (commit 9b5eb1e: a candidate replaces the answer only if it fits the curvature 5% better, also
#     when the answer scores under orientation_min): changes only pairs whose answer entered the turn search under
#     0.7 and was switched to a candidate within 5% of it (info orientation_before_turn, curvature_discrepancy*):
python scripts/benchmark.py --target-vertices 2000 --dense-samples 0 --dataset scape --pairs mesh026:mesh008,mesh005:mesh059 \
    --out results/e2_scape_turn_rule_9b5eb1e.json
# --- session 9, the tolerant curvature judge (commit ef661dd: TURN_CURVATURE_TOLERANCE = 0.03). The candidates do
#     not depend on the judge, so compare_turn_judges.py runs the match only (no evaluation) and records both
#     judges' choices on the same candidates (results/turn_judges_*.json; run in parts, two processes at a time);
#     only the pairs whose choice changed are rerun by benchmark.py, and report.py replaces their rows (`~`).
python scripts/compare_turn_judges.py --dataset scape --out results/turn_judges_scape.json
python scripts/compare_turn_judges.py --dataset tosca --out results/turn_judges_tosca.json
python scripts/compare_turn_judges.py --dataset e4 --out results/turn_judges_e4.json
T9="python scripts/benchmark.py --target-vertices 2000 --dense-samples 0"
$T9 --dataset scape --pairs mesh006:mesh057,mesh015:mesh054,mesh022:mesh027,mesh025:mesh058,mesh034:mesh025,mesh038:mesh026,mesh053:mesh040,mesh057:mesh036,mesh062:mesh026,mesh063:mesh038,mesh068:mesh060 \
    --out results/e2_scape_turn_judge_d9e50ac.json
$T9 --dataset tosca --pairs cat10:cat3,centaur5:centaur2,michael16:michael7,michael6:michael16 --out results/e2_tosca_turn_judge_d9e50ac.json
$T9 --dataset e4 --pairs michael0:mesh000,michael11:mesh000,michael15:mesh000,michael19:mesh000 --out results/e4_turn_judge_d9e50ac.json
# --- session 10, a mirrored answer's way out (commit e16bee8, matcher._mirror_exit). Only a pair whose answer
#     scores under 0.5 when the turn search starts and that the 5% rule does not switch can change: on the
#     protocol (results/turn_judges_*.json, orientation_before_turn and choice) TOSCA michael0 -> michael2 and
#     SCAPE mesh026 -> mesh008 (its only candidate at 0.5 or more is a turn without a rival: it keeps its answer).
$T9 --dataset tosca --pairs michael0:michael2 --out results/e2_tosca_mirror_exit_e16bee8.json
$T9 --dataset scape --pairs mesh026:mesh008 --out results/e2_scape_mirror_exit_e16bee8.json  # ran at 2d0aea6 (results only after e16bee8)
#     held out, the default on E1 (never run with the turn search before), in two parts side by side at 1 thread:
OMP_NUM_THREADS=1 $T9 --dataset e1 --every 2 --offset 0 --out results/e1_default_e16bee8_part0.json
OMP_NUM_THREADS=1 $T9 --dataset e1 --every 2 --offset 1 --out results/e1_default_e16bee8_part1.json
#     E3 and E5 with the default (commit e83e1fc, same matcher as e16bee8), each in two parts, E3 beside E5 at 1 thread:
OMP_NUM_THREADS=1 $T9 --dataset e3 --every 23 --out results/e3_default_e83e1fc.json
OMP_NUM_THREADS=1 $T9 --dataset e3 --every 23 --offset 11 --out results/e3_offset11_default_e83e1fc.json
OMP_NUM_THREADS=1 $T9 --dataset e5 --every 23 --out results/e5_default_e83e1fc.json
OMP_NUM_THREADS=1 $T9 --dataset e5 --every 23 --offset 11 --out results/e5_offset11_default_e83e1fc.json
#     b506da6: the way out only on nearly closed data meshes (the holed E5 rows it harmed); reruns of what it can touch:
$T9 --dataset tosca --pairs michael0:michael2 --out results/e2_tosca_mirror_exit_closed_b506da6.json
$T9 --dataset e5 --every 23 --offset 11 --out results/e5_offset11_closed_b506da6.json
$T9 --dataset e1 --pairs michael15:michael0 --out results/e1_michael15_closed_b506da6.json
# dense-label errors with the default (the E2 runs above skip them): every 6th SCAPE pair, at commit 551082c
python scripts/benchmark.py --target-vertices 2000 --dataset scape --every 6 --dense-samples 1000 --out results/e2_scape_every6_dense_551082c.json
python scripts/bench_matcher.py --quick --out results/bench_matcher_e82c359.json   # cost after the session-9 judge
python scripts/bench_matcher.py --quick            # cost, turn search on (f7d2612) -> results/bench_matcher.json
python scripts/bench_labelling.py --meshes 12      # throughput, turn search on (f7d2612) -> results/bench_labelling.json
# (the turn-off labelling figures of a792cc2: results/bench_labelling_a792cc2.json, same command then)
# --- the paper's unary (commit 08b281b; `--descriptor none` reproduces it with the current code)
$B --dataset scape --every 3 --descriptor none --out results/e2_scape_08b281b.json
$B --dataset e4 --every 2 --descriptor none --out results/e4_f30900a.json   # 7 of its pairs ran at f30900a
$B --dataset e4 --pairs michael8:mesh000,michael10:mesh000,michael12:mesh000 --descriptor none \
   --out results/e4_fallback_08b281b.json                         # the 3 E4 pairs f30900a's fallback rule touched
# --- commit a43355b: WKS without the cap (`--descriptor-cap 0` reproduces it)
$B --dataset scape --every 3 --descriptor-cap 0 --out results/e2_scape_wks_a43355b.json
$B --dataset tosca --every 2 --descriptor-cap 0 --out results/e2_tosca_wks_a43355b.json
# --- older commits (no polish, orientation threshold 0.5, no restarts); the flags they need now
#     to reproduce that code path are not available: rerun them at their commit
$B0 --dataset tosca --every 2 --out results/e2_tosca_f2bdd9a.json  # E2 TOSCA (27), commit f2bdd9a
$B0 --dataset scape --every 3 --out results/e2_scape_7ec3a0b.json  # E2 SCAPE (23), commit 7ec3a0b
$B0 --dataset e4 --out results/e4_7ec3a0b.json                     # E4 (20), commit 7ec3a0b
$B0 --dataset tosca --every 4 --gmds --orientation symmetry \
   --out results/e2_tosca_symmetry.json                           # E2 TOSCA, GMDS, symmetry mode (0734ef2)
$B0 --dataset tosca --pairs michael1:michael10,michael5:michael7 --dense-samples 0 \
   --out results/e2_tosca_michael_default.json                    # the 2 pairs "symmetry" changed, default mode
$B0 --dataset scape --every 12 --pyfm --dense-samples 0 \
   --out results/e2_scape_pyfm.json                               # E2 SCAPE with pyFM in the same run (0b3592b)
$B0 --dataset e1 --every 3 --gmds --dense-samples 0 --no-features --out results/e1_0b3592b.json  # E1 T_e (0b3592b)
$B0 --dataset e4 --every 2 --gmds --out results/e4_gmds.json       # E4 with GMDS (0b3592b)
$B0 --dataset e3 --every 23 --dense-samples 0 --out results/e3_0b3592b.json  # E3 resolution (0b3592b)
$B0 --dataset e5 --every 23 --dense-samples 0 --out results/e5_0b3592b.json  # E5 holes (0b3592b)
python scripts/bench_labelling.py --meshes 12 --out results/bench_labelling_ce3074e.json  # at ce3074e (not kept: its figures are quoted in the README)
python scripts/bench_labelling.py --meshes 12 --geodesics dijkstra --out results/bench_labelling_dijkstra.json  # at ce3074e
python scripts/bench_labelling.py --meshes 12 --data-vertices 2000 --out results/bench_labelling_2000.json    # at ce3074e
python scripts/report.py results/e2_tosca_turn_mirrored_4163042.json+results/e2_tosca_every6_offset3_turn_4163042.json+results/e2_tosca_rest_turn_a1f3101.json~results/e2_tosca_turn_affected_c4cb9a6.json~results/e2_tosca_turn_judge_d9e50ac.json~results/e2_tosca_mirror_exit_e16bee8.json \
    results/e2_scape_turn_hard_4163042.json~results/e2_scape_offset2_turn_4163042.json+results/e2_scape_rest_turn_a1f3101.json~results/e2_scape_turn_affected_c4cb9a6.json~results/e2_scape_turn_rule_9b5eb1e.json~results/e2_scape_turn_judge_d9e50ac.json \
    results/e4_turn_4163042.json~results/e4_turn_judge_d9e50ac.json \
    results/e2_scape_every6_dense_551082c.json \
    results/e2_tosca.json+results/e2_tosca_offset1.json \
    results/e2_scape.json+results/e2_scape_offset1.json+results/e2_scape_offset2.json results/e4.json \
    results/e1_default_e16bee8_part0.json+results/e1_default_e16bee8_part1.json \
    results/e3_default_e83e1fc.json+results/e3_offset11_default_e83e1fc.json results/e5_default_e83e1fc.json+results/e5_offset11_closed_b506da6.json results/e5_default_e83e1fc.json+results/e5_offset11_default_e83e1fc.json \
    results/e1.json+results/e1_offset1.json+results/e1_offset2.json results/e3.json+results/e3_offset11.json \
    results/e5.json+results/e5_offset11.json results/e2_scape_pyfm_631fe0f.json \
    results/e2_scape_turn_84ca21b.json results/e2_scape_turn_mirrored_84ca21b.json results/e2_tosca_turn_mirrored_84ca21b.json \
    results/e4_turn_84ca21b.json results/e2_tosca_turn_every6_84ca21b.json results/e2_scape_offset1_turn_db83f4f.json \
    results/e2_scape_08b281b.json results/e4_f30900a.json results/e4_fallback_08b281b.json \
    results/e2_tosca_wks_a43355b.json results/e2_scape_wks_a43355b.json \
    results/e2_tosca_f2bdd9a.json results/e2_tosca_symmetry.json results/e2_scape_7ec3a0b.json results/e2_scape_pyfm.json \
    results/e1_0b3592b.json results/e3_0b3592b.json results/e4_7ec3a0b.json results/e4_gmds.json results/e5_0b3592b.json --out BENCHMARKS.md \
    --note "results/e2_tosca_turn_mirrored_4163042.json+results/e2_tosca_every6_offset3_turn_4163042.json+results/e2_tosca_rest_turn_a1f3101.json~results/e2_tosca_turn_affected_c4cb9a6.json~results/e2_tosca_turn_judge_d9e50ac.json~results/e2_tosca_mirror_exit_e16bee8.json=The default (turn_search=True; the judge of session 9, the mirrored answer's way out of session 10) on all 54 pairs: the session-7 runs (commit 4163042: the 3 pairs the old default mirrored, every 6th pair from the 4th) and the 42 others at a1f3101 (session 8: the same turn search, a mesh's candidates polished as one LBP batch, identical results, about 30% faster), with michael0 -> michael2 from its c4cb9a6 rerun (the only change since 4163042 that can touch it; same errors), and the 4 pairs whose choice session 9's tolerant curvature judge (ef661dd) changed, rerun at d9e50ac (results/turn_judges_tosca.json: on the other 50 pairs both judges pick the same candidate, so their rows stand). Match times mix the speeds. The old default (turn search off) on the same pairs: the table of results/e2_tosca.json + results/e2_tosca_offset1.json below. Session 10's way out for a mirrored answer (e16bee8) can change only michael0 -> michael2 (the only TOSCA pair entering the turn search under 0.5 that the 5% rule leaves: results/turn_judges_tosca.json); it reran at e16bee8." \
    --note "results/e2_scape_turn_hard_4163042.json~results/e2_scape_offset2_turn_4163042.json+results/e2_scape_rest_turn_a1f3101.json~results/e2_scape_turn_affected_c4cb9a6.json~results/e2_scape_turn_rule_9b5eb1e.json~results/e2_scape_turn_judge_d9e50ac.json=The default (turn_search=True; the judge of session 9) on all 69 pairs: the session-7 runs at 4163042 (13 hard pairs: the 8 the old default mirrored and 5 the session-6 turn search changed; the last third, 2 pairs in both, its rows kept), the 35 others at a1f3101 (identical results, about 30% faster), the 3 pairs c4cb9a6 can change from their rerun (same errors), and the 2 pairs 9b5eb1e can change (session 9: mesh026 -> mesh008 and mesh005 -> mesh059, their answers kept: the turn-off answers), and the 11 pairs whose choice session 9's tolerant curvature judge (ef661dd) changed, rerun at d9e50ac (results/turn_judges_scape.json: on the other 58 pairs both judges pick the same candidate, so their rows stand). Match times mix the two speeds: a1f3101's 35 pairs alone have a median of 34.2 s (12.9 s with the turn search off). The old default on the same pairs: the table of the three results/e2_scape*.json thirds below." \
    --note "results/e4_turn_4163042.json~results/e4_turn_judge_d9e50ac.json=The default (turn_search=True; the judge of session 9): commit 4163042 (no E4 pair can be changed by c4cb9a6, 9b5eb1e or a1f3101: none enters the turn search under 0.5 or is switched within 5% from under 0.7, and a1f3101 is faster with identical results), with the 4 pairs whose choice session 9's tolerant judge (ef661dd) changed rerun at d9e50ac (results/turn_judges_e4.json). The old default: results/e4.json below." \
    --note "results/e2_scape_every6_dense_551082c.json=The default (turn search, session-9 judge) on every 6th SCAPE pair with the dense-label error at 1,000 source samples (the pooled E2 runs skip it); feature errors equal to the pooled rows pair for pair. The old default (turn search off) on the same 12 pairs: dense no flip 0.1208, feature no flip 0.1108." \
    --note "results/e2_tosca.json+results/e2_tosca_offset1.json=The default up to session 7 (turn search off, now \`--no-turn-search\`). All 54 pairs, in two halves (every 2nd pair from the 1st, session 4, commit a792cc2; from the 2nd, session 5, commit ef9dd26: the same matcher code). The first half was paused 4 times during its first 2 pairs (about 9 minutes in all) for side experiments on the same machine: those 2 match times and its duration include the pauses; errors are unaffected. New targets' templates were built during the runs (in the durations, not in the match times)." \
    --note "results/e2_scape.json+results/e2_scape_offset1.json+results/e2_scape_offset2.json=All 69 pairs, in thirds (every 3rd pair from the 1st, 2nd and 3rd: commits a792cc2, 7b1ac61, ef9dd26, all the matcher code of a792cc2). New targets' templates were built during the runs (in the durations)." \
    --note "results/e1_default_e16bee8_part0.json+results/e1_default_e16bee8_part1.json=The current default (turn search, session-10 matcher e16bee8) on all 50 E1 pairs, with the feature-point errors too (E1's own runs below skip them), in two halves (every 2nd pair from the 1st and the 2nd) run side by side at 1 thread each, so the match times are not clean timings. 45 of the 50 pairs are not E2 pairs (centaur2, centaur3, dog1, dog2, wolf2 to their mesh 0 are), so they are held out for everything the turn search was tuned on. Feature points: 0.0368 flip allowed, 0.0368 no flip, 0 mirrored pairs. The old default (turn search off) on the same pairs: T_e 0.2025 +- 0.0463 (the table of results/e1.json + results/e1_offset1.json + results/e1_offset2.json below)." \
    --note "results/e3_default_e83e1fc.json+results/e3_offset11_default_e83e1fc.json=The default with session 10's way out for a mirrored answer (e83e1fc), the same 6 SCAPE pairs as E3's first runs below, run beside E5 at 1 thread (match times not clean). The way out decided 1 row (mesh059 -> mesh052 at 4,000: 0.2381; 0.2308 with it disabled, NOTES)." \
    --note "results/e5_default_e83e1fc.json+results/e5_offset11_closed_b506da6.json=The default (b506da6: the way out for a mirrored answer only on nearly closed data meshes, so never on these holed ones), the same 6 SCAPE pairs: the first 3 at e83e1fc (the way out decided none of their rows, so they stand), the last 3 rerun at b506da6 at 2 threads. The first part ran beside E3 at 1 thread (match times not clean)." \
    --note "results/e5_default_e83e1fc.json+results/e5_offset11_default_e83e1fc.json=Superseded (the table above is the default): session 10's way out on every mesh (e83e1fc), the same 6 SCAPE pairs, beside E3 at 1 thread. The way out decided 2 rows, both for the worse (mesh035 -> mesh047 with 1% holes: 0.2197 flagged -> a turn, 0.0928 / 0.4421 mirrored; with 5%: a flagged mirror 0.0360 / 0.4107 -> an unflagged turn 0.1008 / 0.4726; counterfactuals from runs with it disabled on the same holes, NOTES)." \
    --note "results/e1.json+results/e1_offset1.json+results/e1_offset2.json=All 50 pairs, in thirds (commits a792cc2, ef9dd26 twice: the same matcher code)." \
    --note "results/e3.json+results/e3_offset11.json=6 SCAPE pairs (every 23rd from the 1st and from the 12th; commits a792cc2 and ef9dd26, the same matcher code)." \
    --note "results/e2_scape_pyfm_631fe0f.json=pyFM (pyfmaps, the protocol's settings) run beside PGSE in the same run on the first SCAPE third, commit 631fe0f (the matcher code of a792cc2 plus a refactor: PGSE's errors equal those of results/e2_scape.json pair for pair)." \
    --note "results/e2_scape_turn_84ca21b.json=turn_search=True (opt-in then: session 6, commit 84ca21b, the then default plus the session-6 turn search), the first SCAPE third: the then default (turn search off) on the same 23 pairs (results/e2_scape.json) 0.0681 / 0.1144 no flip / 3 mirrored at 12.9 s median match. Its info turn_ratio is the pre-switch definition (best other candidate over the first answer); the code after 84ca21b reports it against the final answer." \
    --note "results/e2_scape_turn_mirrored_84ca21b.json=turn_search=True on the other 5 SCAPE pairs that the default mirrors (default: all 5 mirrored, 0.0992 / 0.4534). The match time of mesh069 -> mesh024 (335.7 s) overlapped with a test run on the same 2 cores; errors are unaffected." \
    --note "results/e2_tosca_turn_mirrored_84ca21b.json=turn_search=True on the 3 TOSCA pairs that the default mirrors (default: 0.0762 / 0.4733 / 3)." \
    --note "results/e4_turn_84ca21b.json=turn_search=True on E4 (default, results/e4.json: 0.0506 / 0.0877 / 2 mirrored at 19.2 s median)." \
    --note "results/e2_tosca_turn_every6_84ca21b.json=turn_search=True on every 6th TOSCA pair (9; the default on the same pairs: 0.0500 / 0.0953 / 1 mirrored at 16.0 s median)." \
    --note "results/e2_scape_offset1_turn_db83f4f.json=turn_search=True on the second SCAPE third (commit db83f4f: 84ca21b with turn_ratio reported against the final answer); the default on the same pairs: results/e2_scape_offset1.json." \
    --note "results/e5.json+results/e5_offset11.json=The same 6 SCAPE pairs as E3 (commits a792cc2 and ef9dd26, the same matcher code)." \
    --note "results/e2_scape_08b281b.json=commit 08b281b: the paper's unary (descriptor='none', the default there), polish and the orientation search as now." \
    --note "results/e4_f30900a.json=commit f30900a, the paper's unary (descriptor='none'); its orientation fallback (no candidate at 0.7 or more) took a better-oriented but less probable candidate; 08b281b fixed that. It can only change pairs ending under 0.7: michael8, michael10, michael12, rerun in results/e4_fallback_08b281b.json. The first pairs of this run overlapped with a CI run on the same 2 cores (paused for part of it): its match times are not clean; errors are unaffected." \
    --note "results/e4_fallback_08b281b.json=commit 08b281b, the paper's unary: the 3 pairs of results/e4_f30900a.json that the fallback fix can change." \
    --note "results/e2_tosca_wks_a43355b.json=commit a43355b: WKS without the cap (descriptor_cap=None); polish and the orientation search as now. Without the cap E4 broke (first 3 pairs 0.74 / 0.71 / 0.67, run stopped, not kept)." \
    --note "results/e2_scape_wks_a43355b.json=commit a43355b: WKS without the cap; polish and the orientation search as now." \
    --note "results/e2_tosca_f2bdd9a.json=older code: the paper's unary, no polish, orientation threshold 0.5, no anchored restarts." \
    --note "results/e2_scape_7ec3a0b.json=older code: the paper's unary, no polish, orientation threshold 0.5, no anchored restarts." \
    --note "results/e4_7ec3a0b.json=older code: the paper's unary, no polish, orientation threshold 0.5, no anchored restarts." \
    --note "results/e1_0b3592b.json=commit 0b3592b: the paper's unary, no polish, orientation threshold 0.5." \
    --note "results/e3_0b3592b.json=commit 0b3592b: the paper's unary, no polish." \
    --note "results/e5_0b3592b.json=commit 0b3592b: the paper's unary, no polish." \
    --note "results/e2_tosca_symmetry.json=run with orientation='symmetry' (the default at that commit; the JSON records no orientation setting), older code (no polish). It changed 2 of these 14 pairs; \`results/e2_tosca_michael_default.json\` reruns those 2 with the then default 'search': michael1->michael10 0.1111 and michael5->michael7 0.0494, neither mirrored."
