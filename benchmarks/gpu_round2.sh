#!/usr/bin/env bash
# The second device call of 2026-12-15 (the machine still warm from gpu_round1.sh): the
# paper's reward and binary state on both robots, `front`, side by side for 280 s, each
# evaluated over 100 episodes. Writes under $1.
set -u
# The gpu preset of that day, pinned (the preset has changed since; docs/training.md).
C="--preset gpu --task front --set loop.num_envs=4096 --set dqn.batch_size=4096"
C="$C --set replay.capacity=4194304 --set loop.eval_every=1048576 --set loop.eval_episodes=10"
C="$C --set loop.total_steps=100000000 --set dqn.epsilon_decay_steps=5000000"
bash benchmarks/train_parallel.sh "$1" 280 100 b4_paper_bin "$C" b6_paper_bin "$C --robot biped6"
