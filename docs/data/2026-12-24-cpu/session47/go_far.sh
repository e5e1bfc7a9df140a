#!/usr/bin/env bash
# run TASK CORE SEED MIRROR STAND
. /work/venv/bin/activate
task=$1 core=$2 seed=$3 mirror=$4 stand=$5
export XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
R2="--set loop.num_envs=512 --set dqn.batch_size=1024 --set dqn.updates_per_step=1 --set dqn.learning_rate=1e-5 --set loop.eval_confirm=true --set loop.eval_episodes=100"
taskset -c $core bash benchmarks/cpu_walk.sh runs/s47/${task}_te biped6 $task 20000000 \
  --set env.observation=rich --set teacher=runs/s47/teacher_$task --set teacher_ensemble=true $R2 \
  --set loop.eval_mirror=$mirror --set loop.eval_stand=$stand --set dqn.epsilon_end=0.01 \
  --set dqn.teacher_margin=1.0 --set dqn.teacher_gap=1.0 --set loop.eval_every=512000 --set loop.seed=$seed \
  --set "stages=[{\"task\": \"$task\", \"total_steps\": 20000000, \"init_from_teacher\": true, \"handover_steps\": 16000}]" \
  --quiet
