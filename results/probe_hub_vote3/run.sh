# scripts/probe_hub_vote.py with three hubs on the rows two hubs left unsettled ("kept" or "split"; the
# others cannot change: the third hub is asked only there), 2026-12-24 10:45-10:52, main's working tree
. .venv/bin/activate
export OMP_NUM_THREADS=1
O=results/probe_hub_vote3
for i in 0 1; do (for e in scape e5 e6 e8; do python scripts/probe_hub_vote.py $O/${e}_$i.json --experiment $e --rows unsettled --hubs 3 --shard $i/2; done) > $O/log_$i.txt 2>&1 & done
wait
python scripts/probe_hub_vote.py $O --over results/probe_hub_vote --summary
# E3 on all 207 rows (every E2 SCAPE pair, the data at 4,000 / 2,000 / 1,000 working vertices), three hubs from
# the first: held out from the choice of three hubs and of the flag rule (2026-12-24 11:05-11:28, at c009a34 + docs)
for i in 0 1; do python scripts/probe_hub_vote.py $O/e3_all/e3_$i.json --experiment e3 --rows all --hubs 3 --shard $i/2 > $O/e3_all/log_$i.txt 2>&1 & done
wait
