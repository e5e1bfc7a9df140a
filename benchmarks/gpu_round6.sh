#!/usr/bin/env bash
# Device call of 2026-12-15 (session 5): the behaviours within the robots' walking speed that
# have not been trained (docs/results.md, "How far a robot can walk in an episode"), with
# absorbing terminals at the gpu preset, four runs side by side for $2 seconds (default 420),
# each evaluated over 100 episodes per goal. Writes under $1.
set -u
C="--preset gpu --set dqn.absorbing_terminal=true"
bash benchmarks/train_parallel.sh "$1" "${2:-420}" 100 \
  b4_sideways_abs "$C --task sideways" \
  b4_front_back_abs "$C --task front_back" \
  b6_sideways_abs "$C --task sideways --robot biped6" \
  b6_turn_abs "$C --task turn --robot biped6"
