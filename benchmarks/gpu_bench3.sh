#!/usr/bin/env bash
# What issue 5 still lacks on the GPU, in one device call of under 10 minutes (session 12),
# most wanted first:
#   1. the environment with the fast physics (2 line-search iterations, no torso contacts)
#      around its peak (32,768, 65,536 and 98,304 robots), both robots, against the C engine
#      on the same model: where the best env count lies for the 10x goal;
#   2. XLA's command buffers (CUDA graphs), off and on with WHILE and CONDITIONAL, biped4 at
#      65,536 robots with the fast physics (part 1 has its row at XLA's default flags). Under
#      vmap every line-search step runs for every robot (MJX's scan of lax.cond becomes a
#      select), and each Newton step of the solver's while_loop reads its predicate back on
#      the host; graphs would cut those loops' small-kernel launches, which the line-search
#      count moved (1.31x for 6 -> 2 iterations);
#   3. the training loop's sweep of env counts, biped4 at 4,096 and 65,536 robots;
#   4. biped6 at 131,072 robots with the fast physics (shorter timed runs).
# Each part gets its own timeout, cut to what is left of $2 seconds (default 570) and skipped
# when under 20 s are left; each keeps its finished rows if cut.
#
#   bash benchmarks/gpu_bench3.sh OUT [SECONDS]
set -u
out=$1 budget=${2:-570}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
fast=ls_iterations=2,torso_contacts=0

. "$(dirname "$0")/part.sh"

part 170 bench_env_peak python3 benchmarks/env_throughput.py --envs 32768 65536 98304 \
  --repeats 2 --physics "$fast" --out "$out/bench_env_peak.json"
XLA_FLAGS=--xla_gpu_enable_command_buffer= part 50 xla_cmdbuf_off \
  python3 benchmarks/env_throughput.py --robots biped4 --envs 65536 --repeats 2 \
  --physics "$fast" --out "$out/xla_cmdbuf_off.json"
XLA_FLAGS=--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE \
  part 50 xla_cmdbuf_while python3 benchmarks/env_throughput.py --robots biped4 --envs 65536 \
  --repeats 2 --physics "$fast" --out "$out/xla_cmdbuf_while.json"
part 150 bench_train_sweep python3 benchmarks/train_throughput.py --robots biped4 \
  --envs 4096 65536 --chunk-steps 64 --out "$out/bench_train_sweep.json"
part 80 bench_env_b6_131072 python3 benchmarks/env_throughput.py --robots biped6 \
  --envs 131072 --actions 20 --repeats 1 --physics "$fast" --out "$out/bench_env_b6_131072.json"
echo "done at ${SECONDS}s"
tar czf "$out.tgz" -C "$(dirname "$out")" "$(basename "$out")"
