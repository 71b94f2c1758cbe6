#!/usr/bin/env bash
# Last GPU call of the session (about 3 minutes of device time left): the scan-scaling ratio
# for 1, 16 and 64 members, then the per-action execution times if time remains.
set -o pipefail
source benchmarks/gpu_setup.sh || exit 1
timeout 150 python3 benchmarks/scan_scaling.py --members 1 16 64 --iters-per-chunk 25 --repeats 2 --warmup-steps 0 \
  --json $OUT/scan.json 2>&1 | tee $OUT/scan.log | tail -7
timeout 30 python3 benchmarks/exec_time.py --json $OUT/exec.json 2>&1 | tail -5
