# @package _global_
# The learning benchmark of the trainer (issue 5): the Pick aux task learned on its own with state
# observations on CPU, at scale=cpu_pick (2M env steps). A scale=... given on the command line
# replaces that budget (e.g. scale=smoke). Pick learns with 0.99, the discount it has as an aux task
# and as an M3 skill (the main task's 0.999 would stretch the effective horizon tenfold).
defaults:
  - override /task: pick
  - override /aux: none
  - override /method: monolithic
  - override /ppo: small_budget
  - override /scale: cpu_pick

ppo:
  gamma_main: 0.99
