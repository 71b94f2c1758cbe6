#!/usr/bin/env bash
# GPU call (session 2): `run_all.py` stages scan (1, 16, 64 members) and throughput (train step at
# 256 / 1,024 / 4,096 envs, SAN and MLP), each compiling its programs concurrently; then the
# clean environment table (nothing else running on the host) if the call has time left.
set -o pipefail
source benchmarks/gpu_setup.sh || exit 1
rm -rf /tmp/bench7
pack() { tar czf $OUT/bench7.tgz --exclude=checkpoints -C /tmp bench7; }
python3 benchmarks/run_all.py --out /tmp/bench7 --stages scan --stage-timeout-s 270; pack
python3 benchmarks/run_all.py --out /tmp/bench7 --stages throughput --stage-timeout-s 250; pack
echo "elapsed ${SECONDS}s"
if [ $SECONDS -lt 400 ]; then
  python3 benchmarks/run_all.py --out /tmp/bench7 --stages env --stage-timeout-s 190; pack
fi
