#!/usr/bin/env bash
# Second GPU call: the headline run (train.py defaults, seed 0, until 0.95 reached and held on
# 1,000 fresh targets), its evaluation, the env throughput table, and the SB3 baseline on the
# host's CPU in the background under a fixed wall-clock budget.
set -o pipefail
source benchmarks/gpu_setup.sh || exit 1
python3 -c "import stable_baselines3, torch; print('sb3', stable_baselines3.__version__, 'torch', torch.__version__)"
( OMP_NUM_THREADS=1 timeout 470 python3 benchmarks/sb3_baseline.py --budget-s ${SB3_BUDGET:-330} --eval-every-s 110 \
    --eval-episodes 100 --final-eval-episodes 1000 --eval-workers 6 --torch-threads 1 --device cpu \
    --json $OUT/sb3.json --csv $OUT/sb3_curve.csv --quiet > $OUT/sb3.log 2>&1 ) &
SB3=$!
timeout 330 python3 train.py --num-envs 256 --stop-success 0.95 --time-budget-s ${BUDGET:-210} --eval-every 4 \
  --out /tmp/snn0 2>&1 | tee $OUT/train_snn0.log
cp /tmp/snn0/log.csv $OUT/train_snn0_log.csv; cp /tmp/snn0/summary.json $OUT/train_snn0_summary.json
tar czf $OUT/snn0_policy.tgz -C /tmp/snn0 policy config.json log.csv summary.json learning_curve.png
timeout 60 python3 evaluate.py --checkpoint /tmp/snn0 --episodes 1000 --seed 12345 --json $OUT/eval_snn0.json
timeout 170 python3 benchmarks/env_throughput.py --envs 256 4096 65536 --steps 200 --repeats 3 --json $OUT/env_throughput.json 2>&1 | tail -12
wait $SB3; tail -15 $OUT/sb3.log
