# scripts/probe_hub_vote.py with three hubs, every hub asked on every row (HubCheck(ask="all")), on every row of
# E2 SCAPE, E4, E5, E6, E7 and E8, then E3 (held out); 2026-12-24 12:06-13:33, main's working tree (9c9512d's code,
# the commit that adds ask="all"; its "all" path unchanged since). OMP_NUM_THREADS=1, two streams. Table: flags.md
. .venv/bin/activate
export OMP_NUM_THREADS=1
O=results/probe_hub_all
for i in 0 1; do (for e in scape e4 e5 e6 e7 e8; do python scripts/probe_hub_vote.py $O/${e}_$i.json --experiment $e --rows all --hubs 3 --ask all --shard $i/2; done) > $O/log_$i.txt 2>&1 & done
wait
for i in 0 1; do python scripts/probe_hub_vote.py $O/e3_all/e3_$i.json --experiment e3 --rows all --hubs 3 --ask all --shard $i/2 > $O/e3_all/log_$i.txt 2>&1 & done
wait
python scripts/probe_hub_vote.py $O --flags > $O/flags.md
