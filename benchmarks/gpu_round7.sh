#!/usr/bin/env bash
# Device call of session 6 (2026-12-15): the left-right mirror (dqn.mirror=true) against the
# same configuration without it on `turn`, where the shipped policy turns one way only, and
# the two-sided tasks within biped4's walking speed with it. Four runs side by side at the gpu
# preset with absorbing terminals for $2 seconds (default 420), each evaluated over 100
# episodes per goal. Writes under $1.
set -u
C="--preset gpu --set dqn.absorbing_terminal=true"
M="$C --set dqn.mirror=true"
bash benchmarks/train_parallel.sh "$1" "${2:-420}" 100 \
  b4_turn_abs "$C --task turn" \
  b4_turn_mirror "$M --task turn" \
  b4_sideways_mirror "$M --task sideways" \
  b4_front_back_mirror "$M --task front_back"
