# scripts/probe_hub.py on E2 SCAPE, E5, E6, E8, E4 and E2 TOSCA, two shards each, from a worktree of 8f45788
# (stopped after E2 SCAPE, 2026-12-24 08:57: the rest ran from run_rest.sh, the probe sharded by target)
cd /work/run_8f45788
. /work/main/.venv/bin/activate
export PYTHONPATH=$PWD OMP_NUM_THREADS=1
O=/work/main/results/probe_hub
for i in 0 1; do
  ( for e in scape e5 e6 e8 e4 tosca; do python scripts/probe_hub.py $O/${e}_$i.json --experiment $e --shard $i/2; done ) > $O/log_$i.txt 2>&1 &
done
wait
echo done
