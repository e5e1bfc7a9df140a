#!/usr/bin/env bash
# A walking task trained on a CPU with session 12's CPU recipe (64 robots, batches of 512,
# two updates per step, the shipped `front` policy's network), then its best parameters
# evaluated over 100 episodes per goal. Used for the CPU comparisons in docs/results.md.
#
#   bash benchmarks/cpu_walk.sh OUT_DIR ROBOT TASK TOTAL_STEPS [--set KEY=VALUE ...]
#
# Further arguments go to `bipedrl train` after these, so their --set overrides win.
set -u
out=$1 robot=$2 task=$3 total=$4
shift 4
python3 -m bipedrl train --robot "$robot" --task "$task" \
  --set dqn.absorbing_terminal=true --set dqn.mirror=true \
  --set env.physics.torso_contacts=false --set loop.num_envs=64 --set loop.chunk_steps=250 \
  --set loop.eval_every=512000 --set loop.eval_episodes=100 --set loop.total_steps="$total" \
  --set dqn.batch_size=512 --set dqn.updates_per_step=2 --set dqn.learning_rate=3e-4 \
  --set dqn.n_step=3 --set dqn.epsilon_decay_steps=4000000 --set dqn.target_period=500 \
  --set replay.capacity=1000000 --set dqn.max_grad_norm=10 --set dqn.hidden=[250,250] \
  "$@" -o "$out" --overwrite || exit
python3 -m bipedrl eval "$out" --episodes 100 --json > "$out.eval.json"
cat "$out.eval.json"
