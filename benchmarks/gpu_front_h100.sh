#!/usr/bin/env bash
# Issue 4's `front` time target on one H100 and issue 5's 10x goal in one device call of under
# 10 minutes (session 20):
#   1. the shipped `biped4/front` recipe (the `gpu` preset, absorbing terminals, the mirror, no
#      torso contacts) trained from scratch to its 200M-transition budget, the whole process
#      timed from launch to exit (compilation included);
#   2. its best parameters evaluated over 100 episodes (seed 0) and 300 (seed 1) on the card;
#   3. with what is left, the environment with the fast physics around its peak against the C
#      engine and `mujoco.rollout` on the same machine (gpu_bench3.sh's first part).
#
# EXTRA adds `--set` options to the training run (session 41: two seeds of the shipped recipe
# ran in 307-321 s but reached 85-95 % success, docs/results.md "biped4 `front` from scratch
# on an H100"), e.g. EXTRA='--set loop.eval_confirm=true --set dqn.learning_rate=1e-4'.
#
#   [EXTRA='--set ...'] bash benchmarks/gpu_front_h100.sh OUT [SECONDS]
set -u
out=$1 budget=${2:-570}
read -ra extra <<<"${EXTRA:-}"
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
. "$(dirname "$0")/part.sh"

start=$SECONDS
part 420 train python3 -m bipedrl train --preset gpu --task front \
  --set dqn.absorbing_terminal=true --set dqn.mirror=true --set env.physics.torso_contacts=false \
  "${extra[@]}" -o "$out/run" --overwrite --quiet
echo "train process wall $((SECONDS - start)) s (launch to exit, compilation included)" \
  | tee -a "$out/train.txt"
export XLA_PYTHON_CLIENT_MEM_FRACTION=0.3
(python3 -m bipedrl eval "$out/run" --episodes 100 --json >"$out/eval_seed0.json" \
  2>"$out/eval_seed0.log") &
(python3 -m bipedrl eval "$out/run" --episodes 300 --seed 1 --json >"$out/eval_seed1_300.json" \
  2>"$out/eval_seed1_300.log") &
wait
unset XLA_PYTHON_CLIENT_MEM_FRACTION
for f in "$out"/*.json; do echo "== $f"; cat "$f"; echo; done
part 170 bench_env_peak python3 benchmarks/env_throughput.py --envs 32768 65536 98304 \
  --repeats 2 --physics ls_iterations=2,torso_contacts=0 --out "$out/bench_env_peak.json"
echo "done at ${SECONDS}s"
tar czf "$out.tgz" --exclude=latest -C "$(dirname "$out")" "$(basename "$out")"
ls -l "$out.tgz"
