# @package _global_
# The budget of experiment=twin_rearrange: 20M env steps over the main task and its five aux
# tasks on the kinematic twin, 16 envs each (96 in all: the twin steps them as one batch, and
# the learner, not the world, bounds its speed), evaluated at the end on 50 episodes per split.
scale:
  name: twin_rearrange
  total_steps: 20_000_000
  envs_per_task: 16
  eval_episodes: 50
  eval_envs: 10
