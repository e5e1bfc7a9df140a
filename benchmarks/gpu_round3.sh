#!/usr/bin/env bash
# Device call of 2026-12-15 (session 3): the paper's reward with absorbing terminals
# (dqn.absorbing_terminal, docs/reward.md), the gpu preset as it is, side by side for $2
# seconds (default 470): biped4 front, biped6 front, and biped4 balance under 0.4 m/s pushes
# every 50 actions with the rich observation (holding every motor falls in 98 % of those
# episodes: docs/robots.md); each evaluated over 100 episodes. Writes under $1.
set -u
C="--preset gpu --set dqn.absorbing_terminal=true"
bash benchmarks/train_parallel.sh "$1" "${2:-470}" 100 \
  b4_front_abs "$C --task front" \
  b6_front_abs "$C --task front --robot biped6" \
  b4_balance_push_abs "$C --task balance --set env.push_speed=0.4 --set env.observation=rich"
