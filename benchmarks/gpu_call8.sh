#!/usr/bin/env bash
# GPU call (session 3): the scan with TF32 for the networks only (run_all.py stage scan,
# --scan-precision default), then the env step at 256 and 65,536 envs with XLA command buffers
# around the solver's loops, then a TF32 training run (seed 4) if the call has time left.
set -o pipefail
source benchmarks/gpu_setup.sh || exit 1
rm -rf /tmp/bench8
start_packing bench8  # what ran comes back even if the call is cut off
L=${LIMIT:-540}
python3 benchmarks/run_all.py --out /tmp/bench8 --stages scan --scan-precision default --stage-timeout-s 280 | tail -8; pack; echo "elapsed ${SECONDS}s"
CB_WHILE="--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,WHILE,CONDITIONAL --xla_gpu_graph_min_graph_size=1"
XLA_FLAGS="$CB_WHILE" timeout 90 python3 benchmarks/env_throughput.py --envs 256 65536 --steps 200 --repeats 3 \
  --skip-default-options --skip-classic 2>&1 | grep -A4 "^XLA_FLAGS" | tee /tmp/bench8/env_cmdbuf.log; echo "elapsed ${SECONDS}s"
if [ $SECONDS -lt $((L - 180)) ]; then
  python3 benchmarks/run_all.py --out /tmp/bench8 --stages success --seeds 4 --budget-s 100 --stage-timeout-s 230 \
    --train-args --network-precision default | grep -vE "^\s+\[ " | tail -12
fi
stop_packing
