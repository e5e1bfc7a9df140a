#!/usr/bin/env bash
# Shipped policies under the stand rule (docs/results.md, "biped6 stands on its goal by a
# rule"): each over the status table's seeds, 0 (100 episodes per goal), 1 (300, or 200 for
# tasks of three goals) and 4 (1,000), on one CPU thread, one JSON file per evaluation.
#
#   bash benchmarks/stand_evals.sh OUT_DIR RULE POLICY [POLICY ...]    e.g. hold biped6/turn
set -u
out=$1 rule=$2
shift 2
mkdir -p "$out"
export XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
for name in "$@"; do
  case $name in */three | */turn) per_goal=200 ;; *) per_goal=300 ;; esac
  for run in "0 100" "1 $per_goal" "4 1000"; do
    set -- $run
    file="$out/${name/\//_}_${rule}_seed$1.json"
    python3 -m bipedrl eval "$name" --stand "$rule" --seed "$1" --episodes "$2" --json \
      > "$file.tmp" && mv "$file.tmp" "$file" || exit
  done
done
