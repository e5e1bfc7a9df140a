#!/usr/bin/env bash
# Generations on one GPU from a shipped rich-state policy (session 15): each TASK is trained
# as a second generation of TEACHER (its weights as the start, learning rate LR (default
# 3e-5), the teacher acting for the first HANDOVER transitions (default 20M)), all TASKs side
# by side on the card for SECONDS each, then evaluated over 100 episodes per goal
# (benchmarks/train_parallel.sh). The recipe is the CPU one that took biped4's rich `front`
# run to `far` (docs/results.md, "`far` through a generation"), at the `gpu` preset's robots
# and batch. A `{task}` in TEACHER stands for each TASK, so that every task can learn from
# its own earlier run (session 29: `runs/b6gen/{task}`).
# The robot is the teacher's when TEACHER is a shipped name (`biped6/front` trains biped6);
# a run directory as TEACHER trains ROBOT (default biped4). EXTRA holds further options for
# every run (session 31: `EXTRA='--set loop.eval_mirror=mean'` chooses each best under the
# `mean` mirror rule, by which biped6's `turn` and `sideways` walk best). Without it, each run
# chooses its best under the mirror and stand rules its teacher acts by (its `policy.json`,
# else its run's `loop.eval_mirror` and `loop.eval_stand`; session 43). A TASK written
# TASK:RATE trains at learning rate RATE instead of LR, as the run TASK_RATE, so that one
# call compares rates side by side (session 51: `far:3e-5 far:1e-4`). A long generation
# wants the card to itself (session 52: four runs sharing it train at a third of the speed
# each and spend more than half their clocks evaluating; the last example below, alone).
#
#   bash benchmarks/gpu_generations.sh OUT SECONDS TEACHER TASK[:RATE] [TASK[:RATE] ...]
#   e.g. bash benchmarks/gpu_generations.sh /tmp/r/gen 420 biped4/three front_back sideways
#        ROBOT=biped6 LR=1.5e-5 HANDOVER=10000000 \
#          bash benchmarks/gpu_generations.sh runs/b6gen2 400 'runs/b6gen/{task}' turn
#        ROBOT=biped6 LR=1.5e-5 HANDOVER=10000000 EXTRA='--set loop.eval_mirror=mean' \
#          bash benchmarks/gpu_generations.sh runs/b6gen3 380 'biped6/{task}' turn sideways
#        ROBOT=biped6 LR=1e-5 HANDOVER=16000 EXTRA='--set dqn.teacher_margin=1.0' \
#          bash benchmarks/gpu_generations.sh runs/b6gen4 400 'biped6/{task}' far three
#        ROBOT=biped6 HANDOVER=16384 \
#          bash benchmarks/gpu_generations.sh runs/b6rates 400 'biped6/{task}' far:3e-5 far:1e-4
#        ROBOT=biped6 HANDOVER=16384 EXTRA='--set loop.eval_confirm=true --set loop.eval_every=16777216' \
#          bash benchmarks/gpu_generations.sh runs/b6far 470 'biped6/{task}' far:1e-4
set -u
out=$1 seconds=$2 teacher=$3
shift 3
robot=${ROBOT:-biped4}
case $teacher in biped4/* | biped6/*) [ -d "$teacher" ] || robot=${teacher%%/*} ;; esac
. "$(dirname "$0")/generation.sh"
runs=()
for spec in "$@"; do
  task=${spec%%:*} name=$spec lr=${LR:-}
  [ "$task" = "$spec" ] || { lr=${spec#*:}; name=${task}_$lr; }
  from=${teacher//\{task\}/$task}
  rules=$(python3 -c 'import sys; from bipedrl.policy import load_policy
p = load_policy(sys.argv[1], ensemble=False); print(p.mirror, p.stand)' "$from") || exit
  read -r mirror stand <<<"$rules"
  runs+=("$name" "$(LR=$lr generation_options "$robot" "$from" "$task") --set loop.eval_mirror=$mirror --set loop.eval_stand=$stand ${EXTRA:-}")
done
bash "$(dirname "$0")/train_parallel.sh" "$out" "$seconds" 100 "${runs[@]}"
