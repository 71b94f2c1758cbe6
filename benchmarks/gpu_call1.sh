#!/usr/bin/env bash
# First GPU call: a vmapped sweep of the default SAN config over actor lr and exploration noise,
# with periodic evaluation on fresh targets, to see how fast 5 mm is reached.
set -o pipefail
source benchmarks/gpu_setup.sh || exit 1
python3 train.py --num-envs 256 --total-steps 500000000 --time-budget-s ${BUDGET:-330} --eval-every 4 \
  --out /tmp/sweep1 --sweep "actor_lr=3e-4,1e-3 exploration_noise=0.1,0.2" 2>&1 | tee $OUT/sweep1.log
cp /tmp/sweep1/sweep_log.csv /tmp/sweep1/sweep.csv $OUT/ 2>/dev/null
tar czf $OUT/sweep1_best.tgz -C /tmp/sweep1 best 2>/dev/null
