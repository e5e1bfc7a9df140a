#!/usr/bin/env bash
# Issue 4's whole biped4 curriculum on one GPU, from scratch (session 49), in parts that each
# fit one device call of under 10 minutes; the runs stay under ROOT between the calls:
#   front       `front` from scratch: the shipped biped4/front's GPU recipe (the `gpu` preset,
#               absorbing terminals, the mirror, no torso contacts) with the rich observation,
#               which the walks' generations need; to its 200M-transition budget or SECONDS.
#   far, three  a generation of the stage before (front -> far -> three), alone on the card.
#   rest        front_back, sideways and turn, each a generation of `three`, side by side.
# A generation is gpu_generations.sh's recipe (benchmarks/generation.sh: the teacher's
# weights as the start, learning rate LR (default 3e-5), the teacher acting for the first
# HANDOVER transitions (default 20M)) with each best chosen under the `mean` mirror rule with a second look, and an
# evaluation every 4.2M transitions. A part can start from a kept earlier part: e.g. copy
# docs/data/2026-12-25-h100/session49/front (session 49's `front`) to ROOT/front first.
# Each part stops with SIGINT after min(SECONDS, BUDGET's time left less 15 s) unless its
# steps run out; its launch-to-exit wall (compilation included) is appended to
# ROOT/walls.txt. Last, ROOT is packed into ROOT.tgz without the `latest` checkpoints.
#
#   bash benchmarks/gpu_curriculum.sh ROOT BUDGET PART:SECONDS [PART:SECONDS ...]
#   e.g. bash benchmarks/gpu_curriculum.sh runs/cur 585 front:420 far:400
#        bash benchmarks/gpu_curriculum.sh runs/cur 585 three:540
#        bash benchmarks/gpu_curriculum.sh runs/cur 585 rest:540
#        LR=3e-4 HANDOVER=16384 bash benchmarks/gpu_curriculum.sh runs/cur 585 far:540
set -u
root=$1 budget=$2
shift 2
mkdir -p "$root"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee -a "$root/gpu.txt"
. "$(dirname "$0")/generation.sh"

# generation TEACHER TASK SECONDS: one generation of TEACHER's run on TASK, into ROOT/TASK.
generation() {
  eval "timeout -s INT $3 python3 -m bipedrl train $(generation_options biped4 "$root/$1" "$2") \
    --set loop.eval_mirror=mean --set loop.eval_confirm=true --set loop.eval_every=4194304 \
    -o '$root/$2' --overwrite --quiet" >"$root/$2.log" 2>&1
  echo "exit $?" >>"$root/$2.log"
}

for spec in "$@"; do
  part=${spec%%:*} seconds=${spec#*:}
  left=$((budget - SECONDS - 15))
  [ "$left" -lt "$seconds" ] && seconds=$left
  if [ "$seconds" -lt 60 ]; then echo "skipped $part: ${left}s left" | tee -a "$root/walls.txt"; break; fi
  echo "== $part (limit ${seconds}s, at ${SECONDS}s)"
  start=$SECONDS
  case $part in
    front)
      # recipe_options is plain words, split on purpose (unquoted)
      timeout -s INT "$seconds" python3 -m bipedrl train $(recipe_options biped4) --task front \
        -o "$root/front" --overwrite --quiet >"$root/front.log" 2>&1
      echo "exit $?" >>"$root/front.log" ;;
    far) generation front far "$seconds" ;;
    three) generation far three "$seconds" ;;
    rest)
      export XLA_PYTHON_CLIENT_MEM_FRACTION=0.3
      for task in front_back sideways turn; do generation three "$task" "$seconds" & done
      wait
      unset XLA_PYTHON_CLIENT_MEM_FRACTION ;;
    *) echo "unknown part $part: front, far, three or rest" >&2; exit 2 ;;
  esac
  echo "$part wall $((SECONDS - start)) s (launch to exit, compilation included)" \
    | tee -a "$root/walls.txt"
done
for log in "$root"/*.log; do echo "== $log"; tail -n 3 "$log"; done
tar czf "$root.tgz" --exclude=latest -C "$(dirname "$root")" "$(basename "$root")"
ls -l "$root.tgz"
