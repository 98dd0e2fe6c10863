# scripts/probe_hub_vote.py with two hubs, from the main checkout's working tree on 2026-12-24 10:20-10:45
# (the vote's code as committed with these files; the flag of a "kept" row was changed after the first
# runs, so --summary derives every row's flag from its verdict). OMP_NUM_THREADS=1, two streams.
. .venv/bin/activate
export OMP_NUM_THREADS=1
O=results/probe_hub_vote
for i in 0 1; do (for e in scape e5 e6 e8; do python scripts/probe_hub_vote.py $O/${e}_$i.json --experiment $e --shard $i/2; done) > $O/log_$i.txt 2>&1 & done
wait
# E6 on every row (its first hub, SCAPE mesh000, is not the one results/probe_hub used, TOSCA michael1;
# one target, so shard 1 had no rows then: the probe now splits a single target's rows)
python scripts/probe_hub_vote.py $O/e6_all/e6_0.json --experiment e6 --rows all --shard 0/2 > $O/e6_all/log_0.txt 2>&1
for i in 0 1; do python scripts/probe_hub_vote.py $O/e7_$i.json --experiment e7 --rows all --shard $i/2 > $O/log_e7_$i.txt 2>&1 & done
wait
python scripts/probe_hub_vote.py $O --summary
