#!/usr/bin/env bash
# GPU call (session 3): env step variants at 256 / 65,536 envs (solver iterations, scan
# unrolling, automatic reset); cold compile with and without XLA's GEMM autotuning; then, if the call has time
# left, the float32 scan on the same card as gpu_call8.sh's TF32 scan.
set -o pipefail
source benchmarks/gpu_setup.sh || exit 1
rm -rf /tmp/bench9
start_packing bench9  # what ran comes back even if the call is cut off
L=${LIMIT:-400}
(cd benchmarks && timeout 150 python3 env_variants.py --envs 256 65536 --variant 2,4,1 --variant 2,4,1,whole --variant 1,4,1 --variant 2,4,8 \
  --json /tmp/bench9/env_variants.json 2>&1 | tee /tmp/bench9/env_variants.log | tail -11)
echo "elapsed ${SECONDS}s"; pack
[ $SECONDS -lt $((L - 200)) ] && timeout 200 python3 benchmarks/compile_time.py --concurrent --repeats 1 --variant default= \
  --variant no_autotune=--xla_gpu_autotune_level=0 --json /tmp/bench9/compile.json > /tmp/bench9/compile.log 2>&1
tail -8 /tmp/bench9/compile.log; echo "elapsed ${SECONDS}s"; pack
if [ $SECONDS -lt $((L - 150)) ]; then
  python3 benchmarks/run_all.py --out /tmp/bench9 --stages scan --scan-precision highest --stage-timeout-s $((L - SECONDS - 10)) | tail -8
fi
stop_packing
