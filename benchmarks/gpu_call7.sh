#!/usr/bin/env bash
# GPU call (session 2): run_all.py stage mlp (the MLP actor, seed 1, the SAN seeds' training
# budget), then stage throughput (train step at 256 / 1,024 / 4,096 envs, SAN and MLP, compiled
# concurrently), then the clean environment table (nothing else running on the host), each only
# if the call has time left for it.
set -o pipefail
source benchmarks/gpu_setup.sh || exit 1
rm -rf "$SNNTD3_CACHE_DIR" /tmp/bench7
start_packing bench7  # what ran comes back even if the call is cut off
B=${BUDGET:-100}
python3 benchmarks/run_all.py --out /tmp/bench7 --stages mlp --seeds 1 --budget-s $B --stage-timeout-s $((B + 120)) \
  | grep -vE "^\s+\[ "; pack; echo "elapsed ${SECONDS}s"
python3 benchmarks/run_all.py --out /tmp/bench7 --stages throughput --stage-timeout-s 200; pack; echo "elapsed ${SECONDS}s"
if [ $SECONDS -lt 400 ]; then
  python3 benchmarks/run_all.py --out /tmp/bench7 --stages env --stage-timeout-s 180; pack
fi
stop_packing
