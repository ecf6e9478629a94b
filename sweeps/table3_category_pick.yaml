# @package _global_
# Table 3 (tab:lang_pick): Category Pick (pick the object named by a one-hot over 20 categories)
# with the coordinate pick task as the only aux task (relevance w = 1). AuxDistill uses
# lambda = 0.5; No Distillation and RL Curriculum use the same aux task; Monolithic trains
# Category Pick alone with all envs. 3 seeds each.
#
#   auxdistill-train -m +sweep=table3_category_pick                     # scale=cpu (the default)
#   auxdistill-train -m +sweep=table3_category_pick scale=smoke seed=0  # smoke test
#   auxdistill-train -m +sweep=table3_category_pick scale=paper scale.total_steps=140_000_000 \
#       scale.envs_per_task=64
#
# Seeds: 0, 1, 2. Budget: set by `scale`, not here (the paper: 140M steps over both tasks, with
# "16 environment workers with 8 environments for each" task on each of 8 GPUs: 64 per task).
# Observations: RGB at every scale, as in the paper (this file's obs override beats the depth of
# scale=paper): Category Pick names its target only by category, which state or depth cannot
# show, and validation refuses those modes for it. The paper's learning rate for this task, 2e-4
# decayed linearly over 200M steps of a 140M-step run (so it ends at 0.3 x 2e-4), is a method
# setting, so it is set here for every method; the decay horizon is relative (200 / 140 of the
# budget), so it holds at every scale. The discount is the coordinate pick's, 0.99 (ppo.gamma_aux),
# for Category Pick too: "All other RL-training parameters are similar to coordinate pick,
# including the reward structure, episode horizon length" (700 steps), and the paper gives 0.999
# for "the longer horizon of the rearrangement task".
# Evaluation: the paper uses 1,000 train and 1,000 held-out episodes; our eval split holds 600
# Category Pick episodes, so scale.eval_episodes=600 is the most it takes (more is refused before
# training). Category Pick has no easy/hard split: one list per split, the table's All column.
# Per-method settings (lambda) are the variant files in sweeps/table3_category_pick/.
defaults:
  - override /task: category_pick
  - override /aux: coordinate_pick
  - override /obs: rgb

sweep: table3_category_pick
variant: ${method.name}
ppo:
  lr: 2.0e-4
  lr_decay_horizon: 1.4285714  # 200M / 140M
  gamma_main: 0.99

hydra:
  sweeper:
    params:
      +sweep/table3_category_pick@_global_: auxdistill,monolithic,no_distill,rl_curriculum
      seed: 0,1,2
