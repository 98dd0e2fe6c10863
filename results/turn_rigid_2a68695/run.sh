# turn_judge="rigid" (the default otherwise) on the rows where the default (protocol_4654faa) searched:
# every other row decides by the isometry decision alone, which the turn judge never touches.
cd /work/run_2a68695
. /work/main/.venv/bin/activate
export PYTHONPATH=$PWD OMP_NUM_THREADS=1
O=/work/main/results/turn_rigid_2a68695
B="python scripts/benchmark.py --target-vertices 2000 --resume --cache-dir /work/main/results/cache --turn-judge rigid --dense-samples 0"
( $B --dataset e5 --holes 0.01,0.03,0.05 --every 2 --offset 0 --pairs mesh002:mesh055,mesh005:mesh059,mesh007:mesh019,mesh008:mesh068,mesh009:mesh070,mesh011:mesh021,mesh012:mesh060,mesh018:mesh006,mesh019:mesh035,mesh021:mesh045,mesh024:mesh048,mesh025:mesh058,mesh029:mesh043,mesh030:mesh049,mesh032:mesh046,mesh033:mesh064,mesh038:mesh026,mesh039:mesh046,mesh042:mesh028,mesh044:mesh056,mesh046:mesh011,mesh048:mesh007,mesh049:mesh040,mesh050:mesh055,mesh054:mesh031,mesh058:mesh029,mesh059:mesh052,mesh062:mesh026,mesh065:mesh033,mesh068:mesh060,mesh069:mesh024 --out $O/e5.json
  $B --dataset e7 --resolutions 1000,2000,4000 --pairs michael10:mesh000,michael11:mesh000,michael12:mesh000,michael13:mesh000,michael14:mesh000,michael17:mesh000,michael18:mesh000,michael1:mesh000,michael2:mesh000,michael3:mesh000,michael5:mesh000,michael6:mesh000,michael8:mesh000,michael9:mesh000 --out $O/e7.json ) > $O/stream_a.log 2>&1 &
( $B --dataset e5 --holes 0.01,0.03,0.05 --every 2 --offset 1 --pairs mesh002:mesh055,mesh005:mesh059,mesh007:mesh019,mesh008:mesh068,mesh009:mesh070,mesh011:mesh021,mesh012:mesh060,mesh018:mesh006,mesh019:mesh035,mesh021:mesh045,mesh024:mesh048,mesh025:mesh058,mesh029:mesh043,mesh030:mesh049,mesh032:mesh046,mesh033:mesh064,mesh038:mesh026,mesh039:mesh046,mesh042:mesh028,mesh044:mesh056,mesh046:mesh011,mesh048:mesh007,mesh049:mesh040,mesh050:mesh055,mesh054:mesh031,mesh058:mesh029,mesh059:mesh052,mesh062:mesh026,mesh065:mesh033,mesh068:mesh060,mesh069:mesh024 --out $O/e5_b.json
  $B --dataset scape --pairs mesh002:mesh055,mesh005:mesh059,mesh007:mesh019,mesh009:mesh070,mesh013:mesh038,mesh019:mesh035,mesh024:mesh048,mesh025:mesh058,mesh032:mesh046,mesh042:mesh028,mesh048:mesh007,mesh049:mesh040,mesh050:mesh055,mesh058:mesh029,mesh059:mesh052,mesh062:mesh026,mesh065:mesh033,mesh069:mesh024,mesh070:mesh002 --out $O/e2_scape.json
  $B --dataset tosca --pairs cat10:cat3,cat1:cat10,cat3:cat2,cat6:cat3,cat7:cat1,cat9:cat5,dog1:dog0,dog2:dog0,dog3:dog6,dog5:dog3,horse10:horse7,michael11:michael4,michael12:michael15,michael13:michael2,michael14:michael5,michael15:michael14,michael16:michael7,michael18:michael4,michael1:michael10,michael4:michael5,michael5:michael7,michael6:michael16,michael8:michael9,michael9:michael13 --out $O/e2_tosca.json
  $B --dataset e4 --pairs michael11:mesh000,michael12:mesh000,michael13:mesh000,michael17:mesh000,michael1:mesh000,michael5:mesh000 --out $O/e4.json
  $B --dataset e6 --pairs mesh007:michael0,mesh020:michael0,mesh031:michael0,mesh045:michael0,mesh048:michael0,mesh059:michael0 --out $O/e6.json ) > $O/stream_b.log 2>&1 &
wait
echo done
