# twin_judge="median" with the default hybrid on the experiments it can change (data meshes with a
# boundary: E5, E7, E4, E2 TOSCA), two streams
cd /work/run_42b7fa2
. /work/main/.venv/bin/activate
export PYTHONPATH=$PWD OMP_NUM_THREADS=1
O=/work/main/results/median_42b7fa2
B="python scripts/benchmark.py --target-vertices 2000 --resume --cache-dir /work/main/results/cache --twin-judge median"
( $B --dataset e5 --holes 0.01,0.03,0.05 --every 2 --offset 0 --dense-samples 0 --out $O/e5.json
  $B --dataset e4 --dense-samples 0 --out $O/e4.json
  $B --dataset tosca --out $O/e2_tosca.json ) > $O/stream_a.log 2>&1 &
( $B --dataset e5 --holes 0.01,0.03,0.05 --every 2 --offset 1 --dense-samples 0 --out $O/e5_b.json
  $B --dataset e7 --resolutions 1000,2000,4000 --dense-samples 0 --out $O/e7.json ) > $O/stream_b.log 2>&1 &
wait
echo done
