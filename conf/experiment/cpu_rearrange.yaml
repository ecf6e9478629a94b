# @package _global_
# The main-task learning benchmark on CPU: Rearrange on easy episodes (the receptacle starts open),
# trained with the five aux tasks of the main experiment and distilled (method=auxdistill); the
# comparison is the same command with method=no_distill. State observations, the short-budget PPO
# settings of the skill benchmarks, the main task's discount 0.999. Budget: scale=cpu_rearrange; a
# run stops and resumes from its checkpoint as often as the machine needs.
defaults:
  - override /task: rearrange
  - override /aux: rearrange_all
  - override /method: auxdistill
  - override /ppo: small_budget
  - override /scale: cpu_rearrange

task:
  difficulty: easy
