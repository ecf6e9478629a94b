# Stage 1: aux tasks only for 2/5 of the budget (200M of 500M in the paper); stage 2: main task
# only, under a task id unseen in stage 1. Each stage starts at the full lr and decays it over the
# longer stage's steps (runner.lr_fraction).
name: rl_curriculum
distill_coef: 0.0
curriculum_aux_fraction: 0.4
