# @package _global_
# The learning benchmark: the Pick aux task learned on its own with state observations on CPU, at
# scale=cpu_pick (1M env steps). The other skills' benchmarks (cpu_place, cpu_open_fridge, ...) are
# this setup with another task. A scale=... on the command line replaces the budget (e.g.
# scale=smoke). A skill learns with 0.99, the discount it has as an aux task and as an M3 skill (the
# main task's 0.999 would stretch the effective horizon tenfold).
defaults:
  - override /task: pick
  - override /aux: none
  - override /method: monolithic
  - override /ppo: small_budget
  - override /scale: cpu_pick

ppo:
  gamma_main: 0.99
