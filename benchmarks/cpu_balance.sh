#!/usr/bin/env bash
# `balance` trained on a CPU (it needs no GPU: 768K transitions, about 8 minutes on 2 cores),
# then evaluated over 100 episodes. The shipped biped4/balance and biped6/balance come from
# this (docs/results.md).
#
#   bash benchmarks/cpu_balance.sh OUT_DIR ROBOT [--set KEY=VALUE ...]
#
# Further arguments go to `bipedrl train` after these, so their --set overrides win.
set -u
out=$1 robot=$2
shift 2
python3 -m bipedrl train --robot "$robot" --task balance \
  --set dqn.absorbing_terminal=true --set loop.num_envs=64 --set loop.chunk_steps=250 \
  --set loop.eval_every=64000 --set loop.eval_episodes=50 --set loop.total_steps=768000 \
  --set dqn.batch_size=256 --set dqn.learning_rate=3e-4 --set dqn.n_step=3 \
  --set dqn.epsilon_decay_steps=600000 --set dqn.target_period=500 \
  --set replay.capacity=500000 --set dqn.max_grad_norm=10 \
  "$@" -o "$out" --overwrite || exit
python3 -m bipedrl eval "$out" --episodes 100 --json > "$out.eval.json"
cat "$out.eval.json"
