# orientation="isometry" with twin_judge="rigid" on E5, E6, E7, E2 and E4, two streams
cd /work/run_a4db93f
. /work/main/.venv/bin/activate
export PYTHONPATH=$PWD OMP_NUM_THREADS=1
O=/work/main/results/rigid_a4db93f
B="python scripts/benchmark.py --target-vertices 2000 --resume --cache-dir /work/main/results/cache --orientation isometry --twin-judge rigid"
( $B --dataset e5 --holes 0.01,0.03,0.05 --every 2 --offset 0 --dense-samples 0 --out $O/e5.json
  $B --dataset e6 --dense-samples 0 --out $O/e6.json
  $B --dataset e4 --dense-samples 0 --out $O/e4.json
  $B --dataset scape --dense-samples 0 --every 2 --offset 0 --out $O/e2_scape.json ) > $O/stream_a.log 2>&1 &
( $B --dataset e5 --holes 0.01,0.03,0.05 --every 2 --offset 1 --dense-samples 0 --out $O/e5_b.json
  $B --dataset e7 --resolutions 1000,2000,4000 --dense-samples 0 --out $O/e7.json
  $B --dataset scape --dense-samples 0 --every 2 --offset 1 --out $O/e2_scape_b.json
  $B --dataset tosca --dense-samples 0 --out $O/e2_tosca.json ) > $O/stream_b.log 2>&1 &
wait
echo done
