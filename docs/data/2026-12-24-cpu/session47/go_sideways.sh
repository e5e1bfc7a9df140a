#!/usr/bin/env bash
# biped4 sideways, a margin generation taught by the shipped ensemble: run CORE SEED
. /work/venv/bin/activate
core=$1 seed=$2
export XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
taskset -c $core bash benchmarks/cpu_walk.sh runs/s47/side4_te_s$seed biped4 sideways 20000000 --set env.observation=rich \
  --set teacher=runs/s47/teacher_sideways4 --set teacher_ensemble=true --set dqn.teacher_margin=1.0 --set dqn.teacher_gap=1.0 \
  --set dqn.learning_rate=3e-5 --set loop.eval_mirror=mean \
  --set loop.eval_confirm=true --set loop.eval_episodes=200 --set loop.seed=$seed \
  --set 'stages=[{"task": "sideways", "total_steps": 20000000, "init_from_teacher": true, "handover_steps": 200000}]' --quiet
