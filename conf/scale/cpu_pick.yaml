# @package _global_
# The budget of each skill alone on CPU (experiment=cpu_pick, cpu_place, ...): 1M env steps, 8 envs,
# evaluated on 50 episodes per split (the learning benchmark's protocol).
scale:
  name: cpu_pick
  total_steps: 1_000_000
  envs_per_task: 8
  eval_episodes: 50
