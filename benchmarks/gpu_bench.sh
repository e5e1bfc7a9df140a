#!/usr/bin/env bash
# The benchmarks of issue 5 in one device call of under 10 minutes: environment throughput of
# both robots from 1,024 to 65,536 robots against MuJoCo's C engine, then the training loop
# at the gpu preset's 16,384 robots (and 4,096 for biped4) against the environment alone and a
# host-side DQN loop, then the physics settings' speed and stability (biped4, 4,096 robots,
# four variants: about 10 s of compile each). Writes JSON, tables and a plot under $1; the
# .txt logs keep each finished row as a JSON line, so a part cut by its timeout keeps its rows.
# The host-side DQN baseline of train_throughput.py needs gymnasium (pip install ".[gym]").
# Timeouts as measured on an H100 (session 7): each env count costs about 30 s (two compiles
# and the timed runs), each robot's C baselines about 10 s.
#
#   bash benchmarks/gpu_bench.sh OUT
set -u
out=$1
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
timeout 300 python3 benchmarks/env_throughput.py --envs 1024 4096 16384 65536 \
  --out "$out/bench_env.json" 2>&1 | tee "$out/bench_env.txt"
python3 benchmarks/plot_throughput.py "$out/bench_env.json" "$out/env_throughput.png"
timeout 140 python3 benchmarks/train_throughput.py --robots biped4 --envs 4096 16384 \
  --out "$out/bench_train_biped4.json" 2>&1 | tee "$out/bench_train_biped4.txt"
timeout 130 python3 benchmarks/train_throughput.py --robots biped6 --envs 16384 \
  --out "$out/bench_train_biped6.json" 2>&1 | tee "$out/bench_train_biped6.txt"
timeout 70 python3 benchmarks/physics_settings.py --robots biped4 --envs 4096 --repeats 1 \
  --no-random-speed --variants substeps=10 mjcf iterations=2 ls_iterations=2 \
  --out "$out/physics.json" 2>&1 | tee "$out/physics.txt"
