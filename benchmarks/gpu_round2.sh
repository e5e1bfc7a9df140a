#!/usr/bin/env bash
# The second device call of 2026-12-15 (the machine still warm from gpu_round1.sh): the
# paper's reward and binary state on both robots, `front`, side by side for 280 s, each
# evaluated over 100 episodes. Writes under $1.
set -u
C="--preset gpu --task front --set dqn.epsilon_decay_steps=5000000"
bash benchmarks/train_parallel.sh "$1" 280 100 b4_paper_bin "$C" b6_paper_bin "$C --robot biped6"
