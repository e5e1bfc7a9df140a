# Sourced by gpu_generations.sh and gpu_curriculum.sh: the options of a GPU generation
# (session 15's CPU recipe that took biped4's rich `front` to `far`, at the `gpu` preset's
# robots and batch), so that both scripts train by one recipe, and gpu_curriculum.sh's
# `front` from scratch by the same base options.
#
# recipe_options ROBOT: the options every run of the chain trains with: the `gpu` preset on
# ROBOT, the rich observation, absorbing terminals, the mirror and no torso contacts (the
# shipped biped4/front's GPU recipe with the rich observation).
recipe_options() {
  echo "--preset gpu --robot $1 --set dqn.absorbing_terminal=true --set dqn.mirror=true \
 --set env.physics.torso_contacts=false --set env.observation=rich"
}

# generation_options ROBOT TEACHER TASK: the `bipedrl train` options, as shell words for
# `eval`, that train TASK on ROBOT as a generation of TEACHER (a shipped name or a run
# directory): recipe_options, TEACHER's weights as the start, learning rate LR (default
# 3e-5), and TEACHER acting for the first HANDOVER transitions (default 20M).
generation_options() {
  local stage="{\"task\": \"$3\", \"total_steps\": 2000000000, \"init_from_teacher\": true, \"handover_steps\": ${HANDOVER:-20000000}}"
  echo "$(recipe_options "$1") --set dqn.learning_rate=${LR:-3e-5} --task $3 \
 --set teacher=$2 --set 'stages=[$stage]'"
}
