# scripts/probe_seed_agreement.py on E2 SCAPE, E8, E4, E6 and E5, two shards each, from a worktree of 235ef0d
cd /work/run_235ef0d
. /work/main/.venv/bin/activate
export PYTHONPATH=$PWD OMP_NUM_THREADS=1
O=/work/main/results/probe_seed_agreement
for i in 0 1; do
  ( for e in scape e5 e8 e6 e4; do python scripts/probe_seed_agreement.py $O/${e}_$i.json --experiment $e --shard $i/2; done ) > $O/log_$i.txt 2>&1 &
done
wait
echo done
