# @package _global_
# The budget of experiment=cpu_rearrange: 5M env steps over the main task and its five aux tasks
# (2 envs each, 12 in all), evaluated at the end on 20 episodes per split.
scale:
  name: cpu_rearrange
  total_steps: 5_000_000
  envs_per_task: 2
  eval_episodes: 20
  eval_envs: 4
