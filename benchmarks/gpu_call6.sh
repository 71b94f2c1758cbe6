#!/usr/bin/env bash
# GPU call (session 2, machines scarce: the most needed first). With SCAN=1, run_all.py stage
# scan (1, 16, 64 members, compiled concurrently; the call that measured section 5); then stage
# success for fresh seeds 1-3 of the headline command (seed 0 was the tuning and released run),
# one after another on one persistent compile cache (seed 1 compiles cold, 2 and 3 warm), each
# only if the call has time left for it (LIMIT). The runs come back (without their full orbax
# checkpoints) for CPU evaluation.
set -o pipefail
source benchmarks/gpu_setup.sh || exit 1
rm -rf "$SNNTD3_CACHE_DIR" /tmp/bench
start_packing bench  # what ran comes back even if the call is cut off
B=${BUDGET:-100}
L=${LIMIT:-560}  # seconds this call may run
if [ "${SCAN:-0}" = 1 ]; then  # measured on 2026-12-12 (RESULTS.md section 5); SCAN=1 repeats it first
  python3 benchmarks/run_all.py --out /tmp/bench --stages scan --stage-timeout-s 280; pack; echo "elapsed ${SECONDS}s"
fi
for s in ${SEEDS:-1 2 3}; do
  if [ $SECONDS -gt $((L - B - 40)) ]; then echo "seed $s skipped at ${SECONDS}s"; continue; fi
  python3 benchmarks/run_all.py --out /tmp/bench --stages success --seeds $s --budget-s $B --stage-timeout-s $((B + 130)) \
    | grep -vE "^\s+\[ " ; pack; echo "elapsed ${SECONDS}s"
done
stop_packing
