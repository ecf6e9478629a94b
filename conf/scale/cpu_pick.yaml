# @package _global_
# The budget of experiment=cpu_pick (the Pick aux task alone on CPU): 1M env steps, 8 envs,
# evaluated on 50 episodes per split (the learning benchmark's protocol).
scale:
  name: cpu_pick
  total_steps: 1_000_000
  envs_per_task: 8
  eval_episodes: 50
