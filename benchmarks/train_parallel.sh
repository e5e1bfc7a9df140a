#!/usr/bin/env bash
# Train several configurations side by side on one GPU, each for a fixed wall time, then
# evaluate each run's best parameters. Used for the GPU runs recorded in docs/results.md.
#
#   benchmarks/train_parallel.sh OUT_DIR SECONDS EPISODES NAME "ARGS" [NAME "ARGS" ...]
#
# ARGS are shell words: quote an argument with spaces inside them, e.g. "--set 'stages=[...]'".
# Each NAME gets OUT_DIR/NAME (the run directory), OUT_DIR/NAME.log (training progress) and
# OUT_DIR/NAME.eval.json (`bipedrl eval --json` of its best parameters, EPISODES per goal).
# Training stops with SIGINT after SECONDS (bipedrl saves `latest` and exits 130) unless its
# step budget ends first. The GPU memory is split evenly between the runs (0.9 / N each), so
# run one invocation per card: two at once ask for more than the card has and fail out of
# memory (session 51). Last, OUT_DIR is packed into OUT_DIR.tgz without the runs' `latest`
# checkpoints (the best ones stay), one file that a device call can bring back whole (it
# returns at most 8 files).
set -u
out=$1 seconds=$2 episodes=$3
shift 3
mkdir -p "$out"
n=$(($# / 2))
export XLA_PYTHON_CLIENT_MEM_FRACTION=$(python3 -c "print(round(0.9 / $n, 3))")
names=()
while [ $# -ge 2 ]; do
  name=$1 args=$2
  shift 2
  names+=("$name")
  # ARGS is read as shell words (eval), so a quoted JSON override stays one argument.
  (eval "timeout -s INT $seconds python3 -m bipedrl train $args -o '$out/$name' --overwrite" \
     >"$out/$name.log" 2>&1; echo "exit $?" >>"$out/$name.log") &
done
wait
for name in "${names[@]}"; do
  (python3 -m bipedrl eval "$out/$name" --episodes "$episodes" --json \
     >"$out/$name.eval.json" 2>"$out/$name.eval.log") &
done
wait
for name in "${names[@]}"; do
  echo "== $name"; tail -n 4 "$out/$name.log"; cat "$out/$name.eval.json"; echo
done
tar czf "$out.tgz" --exclude=latest -C "$(dirname "$out")" "$(basename "$out")"
ls -l "$out.tgz"
