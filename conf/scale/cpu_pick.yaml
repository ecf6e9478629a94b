# @package _global_
# The budget of experiment=cpu_pick (the Pick aux task alone on CPU): 2M env steps, 8 envs
# (about 1.5-2 h on 2 cores).
scale:
  name: cpu_pick
  total_steps: 2_000_000
  envs_per_task: 8
