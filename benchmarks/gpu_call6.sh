#!/usr/bin/env bash
# GPU call (session 2): `run_all.py --stages success` for fresh seeds 1-3 of the headline command
# (seed 0 was the tuning and released run), one after another on one persistent compile cache
# (seed 1 compiles cold, 2 and 3 warm), then the MLP actor under the same training budget if the
# call has time left. The runs come back (without their full orbax checkpoints) for CPU evaluation.
set -o pipefail
source benchmarks/gpu_setup.sh || exit 1
rm -rf "$SNNTD3_CACHE_DIR" /tmp/bench
B=${BUDGET:-120}
pack() { tar czf $OUT/bench.tgz --exclude=checkpoints -C /tmp bench; }
for s in ${SEEDS:-1 2 3}; do
  if [ $SECONDS -gt $((560 - B - 40)) ]; then echo "seed $s skipped at ${SECONDS}s"; continue; fi
  python3 benchmarks/run_all.py --out /tmp/bench --stages success --seeds $s --budget-s $B --stage-timeout-s $((B + 130)) \
    | grep -vE "^\s+\[ " ; pack; echo "elapsed ${SECONDS}s"
done
if [ $SECONDS -lt $((560 - B - 90)) ]; then
  python3 benchmarks/run_all.py --out /tmp/bench --stages mlp --seeds 1 --budget-s $B --stage-timeout-s $((B + 120)) \
    | grep -vE "^\s+\[ "; pack
else echo "MLP skipped at ${SECONDS}s: not enough time left in this call"; fi
