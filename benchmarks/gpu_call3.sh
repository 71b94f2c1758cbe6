#!/usr/bin/env bash
# Third GPU call (short device budget): seeds 1-3 of the default SAN as one vmapped sweep,
# the MLP actor beside it, then the scan-scaling ratio for 1 and 16 members and the
# per-action execution times. Each step writes into $OUT as it finishes.
set -o pipefail
source benchmarks/gpu_setup.sh || exit 1
( XLA_PYTHON_CLIENT_MEM_FRACTION=0.35 timeout 170 python3 train.py --actor mlp --num-envs 256 --stop-success 0.95 \
    --time-budget-s 70 --eval-every 4 --out /tmp/mlp0 > $OUT/train_mlp0.log 2>&1; cp /tmp/mlp0/log.csv $OUT/mlp0_log.csv ) &
MLP=$!
XLA_PYTHON_CLIENT_MEM_FRACTION=0.5 timeout 190 python3 train.py --num-envs 256 --time-budget-s 60 --eval-every 4 \
  --out /tmp/seeds --sweep "seed=1,2,3" > $OUT/seeds.log 2>&1; tail -8 $OUT/seeds.log
cp /tmp/seeds/sweep_log.csv $OUT/seeds_log.csv
wait $MLP; tail -3 $OUT/train_mlp0.log
timeout 100 python3 benchmarks/scan_scaling.py --members 1 16 --iters-per-chunk 25 --repeats 2 --json $OUT/scan.json 2>&1 | tail -6
timeout 40 python3 benchmarks/exec_time.py --json $OUT/exec.json 2>&1 | tail -5
