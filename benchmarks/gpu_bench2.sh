#!/usr/bin/env bash
# What gpu_bench.sh left of issue 5, in one device call of under 10 minutes (session 8): the
# training loop of biped6 at the gpu preset and of biped4 at 4,096 and 65,536 robots, the
# environment at the ends of the sweep (256 and 131,072 robots for both robots, 262,144 for
# biped4, shorter timed runs there), and the sole contacts (sphere soles against box feet) on
# both robots. Writes JSON and logs under $1; each part keeps its finished rows if its timeout
# cuts it. Timeouts from session 7's costs on an H100 (about 30 s per env count at 65,536).
#
#   bash benchmarks/gpu_bench2.sh OUT
set -u
out=$1
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
timeout 170 python3 benchmarks/train_throughput.py --robots biped6 --envs 16384 \
  --out "$out/bench_train_biped6.json" 2>&1 | tee "$out/bench_train_biped6.txt"
timeout 120 python3 benchmarks/train_throughput.py --robots biped4 --envs 4096 65536 \
  --out "$out/bench_train_biped4.json" 2>&1 | tee "$out/bench_train_biped4.txt"
timeout 140 python3 benchmarks/env_throughput.py --envs 256 131072 --repeats 2 \
  --out "$out/bench_env_ends.json" 2>&1 | tee "$out/bench_env_ends.txt"
timeout 60 python3 benchmarks/env_throughput.py --robots biped4 --envs 262144 --actions 20 \
  --repeats 1 --out "$out/bench_env_262144.json" 2>&1 | tee "$out/bench_env_262144.txt"
timeout 60 python3 benchmarks/physics_settings.py --robots biped4 biped6 --envs 4096 --repeats 1 \
  --no-random-speed --variants mjcf soles=box \
  --out "$out/physics_soles.json" 2>&1 | tee "$out/physics_soles.txt"
