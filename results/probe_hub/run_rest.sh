# scripts/probe_hub.py on E5, E6, E8, E4 and E2 TOSCA (E2 SCAPE ran first, run.sh), two shards by target, from a worktree of f8e1aab
cd /work/run_f8e1aab
. /work/main/.venv/bin/activate
export PYTHONPATH=$PWD OMP_NUM_THREADS=1
O=/work/main/results/probe_hub
for i in 0 1; do
  ( for e in e5 e6 e8 e4 tosca; do python scripts/probe_hub.py $O/${e}_$i.json --experiment $e --shard $i/2; done ) > $O/log_rest_$i.txt 2>&1 &
done
wait
echo done
