#!/usr/bin/env bash
# A chain of generations on one GPU, alone on the card, in one run (session 19): the first
# stage starts from TEACHER's weights, each later stage from the best of the stage before it
# (init_from_teacher), the teacher acting for each stage's first 20M transitions; learning
# rate 3e-5, the `gpu` preset's robots and batch, the rich observation. Training stops with
# SIGINT after SECONDS (or when the last stage's steps run out); then each stage's best is
# evaluated over 100 episodes per goal (seed 0) and 300 per goal (seed 1).
#
#   bash benchmarks/gpu_chain.sh OUT SECONDS ROBOT TEACHER TASK:STEPS [TASK:STEPS ...]
#   e.g. bash benchmarks/gpu_chain.sh /tmp/r/b6 440 biped6 biped6/front far:100000000 three:150000000
set -u
out=$1 seconds=$2 robot=$3 teacher=$4
shift 4
stages="" tasks=()
for spec in "$@"; do
  task=${spec%%:*} steps=${spec#*:}
  tasks+=("$task")
  stages+="${stages:+, }{\"task\": \"$task\", \"total_steps\": $steps, \"init_from_teacher\": true, \"handover_steps\": 20000000}"
done
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
timeout -s INT "$seconds" python3 -m bipedrl train --preset gpu --robot "$robot" \
  --set dqn.absorbing_terminal=true --set dqn.mirror=true \
  --set env.physics.torso_contacts=false --set env.observation=rich \
  --set teacher="$teacher" --set dqn.learning_rate=3e-5 --set "stages=[$stages]" \
  -o "$out/run" --overwrite >"$out/train.log" 2>&1
echo "train exit $? at ${SECONDS}s" | tee -a "$out/train.log"
tail -n 5 "$out/train.log"
export XLA_PYTHON_CLIENT_MEM_FRACTION=0.15
for i in "${!tasks[@]}"; do
  t=${tasks[$i]}
  (python3 -m bipedrl eval "$out/run" --stage "$i" --task "$t" --episodes 100 --json \
     >"$out/stage$i-$t.eval_seed0.json" 2>"$out/stage$i-$t.eval_seed0.log") &
  (python3 -m bipedrl eval "$out/run" --stage "$i" --task "$t" --episodes 300 --seed 1 --json \
     >"$out/stage$i-$t.eval_seed1_300.json" 2>"$out/stage$i-$t.eval_seed1_300.log") &
done
wait
for f in "$out"/*.json; do echo "== $f"; cat "$f"; echo; done
echo "done at ${SECONDS}s"
tar czf "$out.tgz" --exclude=latest -C "$(dirname "$out")" "$(basename "$out")"
ls -l "$out.tgz"
