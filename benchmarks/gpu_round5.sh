#!/usr/bin/env bash
# Device call of 2026-12-15 (session 4): walking behaviours not trained yet, with absorbing
# terminals (dqn.absorbing_terminal, docs/reward.md) at the gpu preset, side by side for $2
# seconds (default 470), each evaluated over 100 episodes per goal. Writes under $1.
set -u
C="--preset gpu --set dqn.absorbing_terminal=true"
bash benchmarks/train_parallel.sh "$1" "${2:-470}" 100 \
  b4_sideways_abs "$C --task sideways" \
  b4_far_abs "$C --task far" \
  b6_turn_abs "$C --task turn --robot biped6" \
  b6_sideways_abs "$C --task sideways --robot biped6"
