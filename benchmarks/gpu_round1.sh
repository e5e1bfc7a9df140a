#!/usr/bin/env bash
# One device call (2026-12-15): the env benchmark at two counts, then three `front` runs side
# by side for a fixed wall time, each evaluated over 100 episodes. Writes under $1.
set -u
out=$1
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
python3 -c "import jax,mujoco;print(jax.__version__,mujoco.__version__,jax.devices())" | tee -a "$out/gpu.txt"
timeout 150 python3 benchmarks/env_throughput.py --robots biped4 --envs 4096 16384 \
  --out "$out/bench_env.json" 2>&1 | grep -v "^{" | tee "$out/bench_env.txt"
(sleep 170; nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv >>"$out/gpu.txt") &
# The gpu preset of that day, pinned (the preset has changed since; docs/training.md).
C="--preset gpu --task front --set loop.num_envs=4096 --set dqn.batch_size=4096"
C="$C --set replay.capacity=4194304 --set loop.eval_every=1048576 --set loop.eval_episodes=10"
C="$C --set loop.total_steps=100000000 --set dqn.epsilon_decay_steps=5000000"
bash benchmarks/train_parallel.sh "$out" 240 100 \
  b4_prog_rich "$C --set env.reward=progress --set env.observation=rich" \
  b6_prog_rich "$C --robot biped6 --set env.reward=progress --set env.observation=rich" \
  b4_paper_bin "$C"
