#!/usr/bin/env bash
# What issue 5 still lacked after session 41, in two device calls of under 10 minutes
# (session 42):
#   env:   the environment sweep "up to what the memory allows", both robots with the fast
#          physics (2 line-search iterations, no torso contacts), doubling from 262,144 robots
#          (biped4 from 524,288: its 262,144 ran in session 41) until a count does not fit;
#          10 actions a timed run (a run of 1M robots is still 10M control steps). Each row
#          has the device bytes XLA assigned its rollout, the failure its error (the JSON's
#          `failed`), beside the device's allocator limit (`device_bytes_limit`);
#   train: the training loop's sweep of env counts on an H100 at the `gpu` preset, both
#          robots (biped6 never swept; biped4's ran on an H200 in session 29).
# Each part gets its own timeout, cut to what is left of SECONDS (default 570); each keeps
# its finished rows if cut.
#
#   bash benchmarks/gpu_bench5.sh OUT env|train [SECONDS]
set -u
out=$1 what=$2 budget=${3:-570}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
. "$(dirname "$0")/part.sh"

fast=ls_iterations=2,torso_contacts=0
case $what in
  env)
    part 220 env_limit_biped6 python3 benchmarks/env_throughput.py --robots biped6 \
      --envs 262144 524288 1048576 2097152 4194304 --actions 10 --repeats 1 \
      --physics "$fast" --out "$out/env_limit_biped6.json"
    part 220 env_limit_biped4 python3 benchmarks/env_throughput.py --robots biped4 \
      --envs 524288 1048576 2097152 4194304 --actions 10 --repeats 1 \
      --physics "$fast" --out "$out/env_limit_biped4.json"
    ;;
  train)
    part 280 train_sweep_biped6 python3 benchmarks/train_throughput.py --robots biped6 \
      --envs 4096 16384 65536 --host-steps 1000 --out "$out/train_sweep_biped6.json"
    part 280 train_sweep_biped4 python3 benchmarks/train_throughput.py --robots biped4 \
      --envs 4096 16384 65536 --host-steps 1000 --out "$out/train_sweep_biped4.json"
    ;;
  *) echo "gpu_bench5.sh: the second argument is env or train, not '$what'" >&2; exit 2 ;;
esac
echo "done at ${SECONDS}s"
