#!/usr/bin/env bash
# Issue 5's 10x goal with one line-search iteration, in one short device call (session 38).
# On the 2-core CPU (docs/performance.md, "Fewer iterations and the CG solver") one
# line-search iteration instead of two ran the fast physics' forward gait 1.10x faster with no
# falls and the robots within about a centimetre of where two leave them; three solver
# iterations gained nothing there and CG fell. Here, each robot at 65,536 robots with the fast
# physics (2 line-search iterations, no torso contacts) and with one line-search iteration,
# each against the C engine and `mujoco.rollout` on the same model in the same process, biped6
# first (nearest the goal: 9.31x in session 9) and one iteration before two (what a short
# call most needs); then both at 98,304 with one iteration.
#
#   bash benchmarks/gpu_bench4.sh OUT [SECONDS]
set -u
out=$1 budget=${2:-570}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
. "$(dirname "$0")/part.sh"

fast=ls_iterations=2,torso_contacts=0
ls1=ls_iterations=1,torso_contacts=0
for robot in biped6 biped4; do
  part 70 "${robot}_ls1" python3 benchmarks/env_throughput.py --robots $robot --envs 65536 \
    --repeats 2 --physics "$ls1" --out "$out/${robot}_ls1.json"
  part 70 "${robot}_ls2" python3 benchmarks/env_throughput.py --robots $robot --envs 65536 \
    --repeats 2 --physics "$fast" --out "$out/${robot}_ls2.json"
done
part 120 ls1_98304 python3 benchmarks/env_throughput.py --envs 98304 --repeats 1 \
  --physics "$ls1" --out "$out/ls1_98304.json"
echo "done at ${SECONDS}s"
tar czf "$out.tgz" -C "$(dirname "$out")" "$(basename "$out")"
