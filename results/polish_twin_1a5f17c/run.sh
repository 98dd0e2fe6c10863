# polish_twin with the default hybrid: E2 (residual guard) in two streams of one thread
cd /work/run_1a5f17c
. /work/main/.venv/bin/activate
export PYTHONPATH=$PWD OMP_NUM_THREADS=1
O=/work/main/results/polish_twin_1a5f17c
B="python scripts/benchmark.py --target-vertices 2000 --resume --cache-dir /work/main/results/cache --polish-twin"
( $B --dataset tosca --out $O/e2_tosca.json; $B --dataset e4 --dense-samples 0 --out $O/e4.json ) > $O/stream_a.log 2>&1 &
( $B --dataset scape --out $O/e2_scape.json; $B --dataset e6 --dense-samples 0 --out $O/e6.json ) > $O/stream_b.log 2>&1 &
wait
echo done
