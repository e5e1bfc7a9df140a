#!/usr/bin/env bash
# What gpu_bench.sh left of issue 5, in one device call of under 10 minutes (session 8), most
# wanted first: the environment at 65,536 robots with the fast physics (2 line-search
# iterations, no torso contacts) against the C engine on the same model; the contact settings'
# speed and stability (torso contacts off, box feet) on both robots; the training loop of
# biped6 at the gpu preset and of biped4 at 65,536 robots; the environment at the ends of the
# sweep (256 and 131,072 robots for both robots, 262,144 for biped4 with shorter timed runs);
# then, if time is left, biped4's environment at 16,384 robots with and without the XLA flag
# --xla_gpu_triton_gemm_any=true. Each part gets its own timeout, cut to what is left of $2
# seconds (default 570) and skipped when under 20 s are left; each keeps its finished rows if
# cut. Timeouts from session 7's costs on an H100 (about 30 s per env count at 65,536).
#
#   bash benchmarks/gpu_bench2.sh OUT [SECONDS]
set -u
out=$1 budget=${2:-570}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"

. "$(dirname "$0")/part.sh"

part 90 bench_env_fast python3 benchmarks/env_throughput.py --envs 65536 --repeats 2 \
  --physics ls_iterations=2,torso_contacts=0 --out "$out/bench_env_fast.json"
part 80 physics_contacts python3 benchmarks/physics_settings.py --robots biped4 biped6 \
  --envs 4096 --repeats 1 --no-random-speed \
  --variants mjcf torso_contacts=0 torso_contacts=0,ls_iterations=2 soles=box \
  --out "$out/physics_contacts.json"
part 150 bench_train_biped6 python3 benchmarks/train_throughput.py --robots biped6 \
  --envs 16384 --out "$out/bench_train_biped6.json"
part 90 bench_train_biped4 python3 benchmarks/train_throughput.py --robots biped4 \
  --envs 65536 --out "$out/bench_train_biped4.json"
part 110 bench_env_ends python3 benchmarks/env_throughput.py --envs 256 131072 --repeats 1 \
  --out "$out/bench_env_ends.json"
part 50 bench_env_262144 python3 benchmarks/env_throughput.py --robots biped4 --envs 262144 \
  --actions 20 --repeats 1 --out "$out/bench_env_262144.json"
part 45 xla_default python3 benchmarks/env_throughput.py --robots biped4 --envs 16384 \
  --repeats 2 --out "$out/xla_default.json"
XLA_FLAGS=--xla_gpu_triton_gemm_any=true part 45 xla_triton_gemm_any \
  python3 benchmarks/env_throughput.py --robots biped4 --envs 16384 --repeats 2 \
  --out "$out/xla_triton_gemm_any.json"
echo "done at ${SECONDS}s"
