# hole_fill="faired" with the default hybrid on E5 (all 207 rows), two streams
cd /work/run_a711d8d
. /work/main/.venv/bin/activate
export PYTHONPATH=$PWD OMP_NUM_THREADS=1
O=/work/main/results/faired_a711d8d
B="python scripts/benchmark.py --target-vertices 2000 --resume --cache-dir /work/main/results/cache --hole-fill faired --dense-samples 0"
$B --dataset e5 --holes 0.01,0.03,0.05 --every 2 --offset 0 --out $O/e5_a.json > $O/stream_a.log 2>&1 &
$B --dataset e5 --holes 0.01,0.03,0.05 --every 2 --offset 1 --out $O/e5_b.json > $O/stream_b.log 2>&1 &
wait
echo done
