#!/usr/bin/env bash
# Device call of session 9 (2026-12-16): four runs side by side at the gpu preset with
# absorbing terminals, the left-right mirror (dqn.mirror=true) and no torso contacts
# (env.physics.torso_contacts=false, 1.4x faster and the same motion before a fall,
# docs/performance.md), for $2 seconds (default 460), each evaluated over 100 episodes per
# goal: biped4 on turn, front and front_back, biped6 on front. Writes under $1 and packs it
# into $1.tgz; on the lent device write outside $OUT and copy only the archive there
# (`bash benchmarks/gpu_round9.sh /tmp/r9 && cp /tmp/r9.tgz $OUT/`): a call returns 8 files.
set -u
M="--preset gpu --set dqn.absorbing_terminal=true --set dqn.mirror=true"
M="$M --set env.physics.torso_contacts=false"
bash benchmarks/train_parallel.sh "$1" "${2:-460}" 100 \
  b4_turn "$M --task turn" \
  b4_front "$M --task front" \
  b4_front_back "$M --task front_back" \
  b6_front "$M --task front --robot biped6"
