# @package _global_
# The embedded default (make run): finishes within 15 minutes on 2 CPU cores.
scale:
  name: cpu
  # Evaluation is a large share of a CPU run (main-task episodes last up to 1,500 steps).
  eval_episodes: 10
  eval_envs: 4
