#!/usr/bin/env bash
# Third GPU call: seeds 1-3 of the default SAN (one vmapped sweep) with the MLP actor running
# beside it, then the scan-scaling table, the per-action execution times and a warm-cache
# compile. Each step writes into $OUT as it finishes.
set -o pipefail
source benchmarks/gpu_setup.sh || exit 1
( XLA_PYTHON_CLIENT_MEM_FRACTION=0.35 timeout 230 python3 train.py --actor mlp --num-envs 256 --stop-success 0.95 \
    --time-budget-s 100 --eval-every 4 --out /tmp/mlp0 > $OUT/train_mlp0.log 2>&1; cp /tmp/mlp0/log.csv $OUT/mlp0_log.csv ) &
MLP=$!
XLA_PYTHON_CLIENT_MEM_FRACTION=0.5 timeout 240 python3 train.py --num-envs 256 --time-budget-s 80 --eval-every 4 \
  --out /tmp/seeds --sweep "seed=1,2,3" > $OUT/seeds.log 2>&1; tail -8 $OUT/seeds.log
cp /tmp/seeds/sweep_log.csv $OUT/seeds_log.csv
wait $MLP; tail -3 $OUT/train_mlp0.log
timeout 150 python3 benchmarks/scan_scaling.py --members 1 16 64 --iters-per-chunk 25 --repeats 2 --json $OUT/scan.json 2>&1 | tail -7
timeout 40 python3 benchmarks/exec_time.py --json $OUT/exec.json 2>&1 | tail -5
timeout 60 python3 train.py --actor mlp --num-envs 256 --total-steps 64000 --out /tmp/mlp_warm 2>&1 | grep -E "compiled|done"
