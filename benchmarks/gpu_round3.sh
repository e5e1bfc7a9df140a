#!/usr/bin/env bash
# Device call of 2026-12-15 (session 3): the paper's reward with absorbing terminals
# (dqn.absorbing_terminal, docs/reward.md), the gpu preset as it is, side by side for $2
# seconds (default 470): biped4 front, biped6 front and biped4 turn; each evaluated over 100
# episodes per goal. Writes under $1.
set -u
C="--preset gpu --set dqn.absorbing_terminal=true"
bash benchmarks/train_parallel.sh "$1" "${2:-470}" 100 \
  b4_front_abs "$C --task front" \
  b6_front_abs "$C --task front --robot biped6" \
  b4_turn_abs "$C --task turn"
