# twin_judge="trimmed" with the default hybrid, on the untuned experiments (E5, E7, E6), one stream
cd /work/run_4654faa
. /work/main/.venv/bin/activate
export PYTHONPATH=$PWD OMP_NUM_THREADS=1
O=/work/main/results/trimmed_4654faa
B="python scripts/benchmark.py --target-vertices 2000 --resume --cache-dir /work/main/results/cache --twin-judge trimmed --dense-samples 0"
$B --dataset e5 --holes 0.01,0.03,0.05 --out $O/e5.json
$B --dataset e7 --resolutions 1000,2000,4000 --out $O/e7.json
$B --dataset e6 --out $O/e6.json
echo done
