# @package _global_
# The learning benchmark of the trainer (issue 5): the Pick aux task learned on its own with state
# observations on CPU, at scale=cpu_pick (2M env steps). A scale=... given on the command line
# replaces that budget (e.g. scale=smoke).
defaults:
  - override /task: pick
  - override /aux: none
  - override /method: monolithic
  - override /ppo: small_budget
  - override /scale: cpu_pick
