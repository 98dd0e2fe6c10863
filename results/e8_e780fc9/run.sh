# E8 with the default settings, and the template-pose probe, from a worktree of e780fc9
cd /work/run_e780fc9
. /work/main/.venv/bin/activate
export PYTHONPATH=$PWD OMP_NUM_THREADS=1
O=/work/main/results/e8_e780fc9
P=/work/main/results/probe_template_pose
B="python scripts/benchmark.py --target-vertices 2000 --resume --cache-dir /work/main/results/cache"
( $B --dataset e8 --dense-samples 0 --every 2 --offset 0 --out $O/e8.json
  python scripts/probe_template_pose.py $P/a.json --templates mesh000,mesh070,mesh052 ) > $O/stream_a.log 2>&1 &
( $B --dataset e8 --dense-samples 0 --every 2 --offset 1 --out $O/e8_b.json
  python scripts/probe_template_pose.py $P/b.json --templates mesh064,mesh046,mesh047 ) > $O/stream_b.log 2>&1 &
wait
echo done
