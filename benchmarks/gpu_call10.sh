#!/usr/bin/env bash
# GPU call (session 4): env step variants at 256 / 65,536 envs against the options shipped
# before (2 solver iterations, warm start), the full env benchmark with the shipped options
# (classic MuJoCo with the same options on the same host), then where the step's time goes
# at 256 envs (profiler trace, kernels per step).
set -o pipefail
source benchmarks/gpu_setup.sh || exit 1
rm -rf /tmp/bench10
start_packing bench10  # what ran comes back even if the call is cut off
L=${LIMIT:-330}
cd benchmarks
timeout 150 python3 env_variants.py --envs 256 65536 --variant iter=2,on=warmstart+sensor --variant iter=2,on=sensor --variant on=sensor --variant "" \
  --variant physics=only --json /tmp/bench10/env_variants.json 2>&1 \
  | grep -v "^Failed to import" > /tmp/bench10/env_variants.log
tail -12 /tmp/bench10/env_variants.log; echo "elapsed ${SECONDS}s"; pack
[ $SECONDS -lt $((L - 70)) ] && timeout 90 python3 env_throughput.py --envs 256 4096 65536 --skip-default-options \
  --json /tmp/bench10/env.json 2>&1 | grep -v "^Failed to import" | tail -10
echo "elapsed ${SECONDS}s"; pack
[ $SECONDS -lt $((L - 40)) ] && timeout $((L - SECONDS - 5)) python3 env_profile.py --envs 256 --steps 50 --out /tmp/bench10/profile \
  --variant iter=2,on=warmstart+sensor --variant "" 2>&1 | grep -v "^Failed to import" | tee /tmp/bench10/profile.log
echo "elapsed ${SECONDS}s"
stop_packing
