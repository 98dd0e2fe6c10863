cd /work/run_cb578a0
. /work/main/.venv/bin/activate
export PYTHONPATH=$PWD OMP_NUM_THREADS=1
O=/work/main/results/twin_curvature_cb578a0
B="python scripts/benchmark.py --target-vertices 2000 --resume --cache-dir /work/main/results/cache --orientation isometry --twin-judge curvature --dense-samples 0"
$B --dataset e5 --holes 0.01,0.03,0.05 --out $O/e5.json
$B --dataset e7 --resolutions 1000,2000,4000 --out $O/e7.json
$B --dataset e6 --out $O/e6.json
$B --dataset e4 --out $O/e4.json
$B --dataset tosca --out $O/e2_tosca.json
$B --dataset scape --out $O/e2_scape.json
echo done
