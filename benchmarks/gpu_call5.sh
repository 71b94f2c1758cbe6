#!/usr/bin/env bash
# GPU call (session 2): where the compile time goes and which XLA flags shorten it or the
# step latency at 256 envs.
set -o pipefail
source benchmarks/gpu_setup.sh || exit 1
CB_WHILE="--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,WHILE,CONDITIONAL --xla_gpu_graph_min_graph_size=1"
timeout 300 python3 benchmarks/compile_time.py --concurrent --warm --repeats 3 \
  --variant default= --variant no_autotune=--xla_gpu_autotune_level=0 \
  --variant no_triton_gemm=--xla_gpu_enable_triton_gemm=false --variant cmdbuf_while="$CB_WHILE" \
  --json $OUT/compile.json > $OUT/compile.log 2>&1; tail -12 $OUT/compile.log
XLA_FLAGS="$CB_WHILE" timeout 60 python3 benchmarks/env_throughput.py --envs 256 65536 --steps 200 --repeats 3 \
  --skip-default-options --skip-classic 2>&1 | grep -A4 "^XLA_FLAGS" | tee -a $OUT/env_flags.log
