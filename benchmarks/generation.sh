# Sourced by gpu_generations.sh and gpu_curriculum.sh: the options of a GPU generation
# (session 15's CPU recipe that took biped4's rich `front` to `far`, at the `gpu` preset's
# robots and batch), so that both scripts train by one recipe.
#
# generation_options ROBOT TEACHER TASK: the `bipedrl train` options, as shell words for
# `eval`, that train TASK on ROBOT as a generation of TEACHER (a shipped name or a run
# directory): the rich observation, absorbing terminals, the mirror, no torso contacts,
# TEACHER's weights as the start, learning rate LR (default 3e-5), and TEACHER acting for
# the first HANDOVER transitions (default 20M).
generation_options() {
  local stage="{\"task\": \"$3\", \"total_steps\": 2000000000, \"init_from_teacher\": true, \"handover_steps\": ${HANDOVER:-20000000}}"
  echo "--preset gpu --robot $1 --set dqn.absorbing_terminal=true --set dqn.mirror=true \
 --set env.physics.torso_contacts=false --set env.observation=rich \
 --set dqn.learning_rate=${LR:-3e-5} --task $3 --set teacher=$2 --set 'stages=[$stage]'"
}
