. /work/venv/bin/activate
cd /work/snap
C=/work/main/results/cache
R=/work/snap/results
python scripts/benchmark.py --dataset tosca --every 4 --target-vertices 2000 --gmds --cache-dir $C --out $R/e2_tosca.json > /tmp/dbg/r_e2t.log 2>&1
python scripts/benchmark.py --dataset scape --every 3 --target-vertices 2000 --cache-dir $C --out $R/e2_scape.json > /tmp/dbg/r_e2s.log 2>&1
python scripts/benchmark.py --dataset e1 --every 2 --target-vertices 2000 --gmds --dense-samples 0 --cache-dir $C --out $R/e1.json > /tmp/dbg/r_e1.log 2>&1
python scripts/benchmark.py --dataset e4 --every 2 --target-vertices 2000 --gmds --cache-dir $C --out $R/e4.json > /tmp/dbg/r_e4.log 2>&1
python scripts/benchmark.py --dataset e3 --every 12 --target-vertices 2000 --dense-samples 0 --cache-dir $C --out $R/e3.json > /tmp/dbg/r_e3.log 2>&1
python scripts/benchmark.py --dataset e5 --every 12 --target-vertices 2000 --dense-samples 0 --cache-dir $C --out $R/e5.json > /tmp/dbg/r_e5.log 2>&1
echo ALLDONE > /tmp/dbg/r_done
