#!/usr/bin/env bash
# Device call of 2026-12-15 (session 3): generations against scratch on `three` (biped4),
# and `front_back`, with absorbing terminals, side by side for $2 seconds (default 470), each
# evaluated over 100 episodes per goal. Writes under $1.
#   gen:     front for 24M transitions, then three for 400M (cut by the wall time) from the
#            front network (init_from_teacher), the teacher acting with 10 % noise for 8M
#            transitions and the learner's own epsilon-greedy policy after;
#   scratch: three from scratch.
set -u
C="--preset gpu --set dqn.absorbing_terminal=true"
G='stages=[{"task": "front", "total_steps": 24000000}, {"task": "three", "total_steps": 400000000, "teacher_epsilon": 0.1, "init_from_teacher": true, "handover_steps": 8000000}]'
bash benchmarks/train_parallel.sh "$1" "${2:-470}" 100 \
  b4_three_gen "$C --set '$G'" \
  b4_three_scratch "$C --task three" \
  b4_front_back_abs "$C --task front_back"
