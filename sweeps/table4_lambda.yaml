# @package _global_
# Table 4 (tab:dist-coef): AuxDistill with the distillation coefficient lambda in
# {0.01, 0.05, 0.1, 0.5, 1.0}, a single seed as in the paper.
#
#   auxdistill-train -m +sweep=table4_lambda                        # scale=cpu (the default)
#   auxdistill-train -m +sweep=table4_lambda scale=smoke            # smoke test
#   auxdistill-train -m +sweep=table4_lambda scale=paper scale.total_steps=100_000_000
#
# Setting: the paper does not say which episodes Table 4 used. Its lambda = 0.1 row has exactly
# the Eval numbers (30 / 39 / 21) and the Train-Hard number (19) of Table 2's "All Skills" row,
# and differs from Table 1's AuxDistill row (which also uses lambda = 0.1), so we run it in the
# Table 2 setting: the fridge-only distribution with the fridge aux set, 100M steps at paper
# scale. For the Table 1 setting instead, add task=rearrange aux=rearrange_all.
#
# Seeds: 0 (add seeds with seed=0,1,2). Budget: set by `scale`, not here.
defaults:
  - override /task: rearrange_fridge
  - override /aux: fridge_all
  - override /method: auxdistill

sweep: table4_lambda
variant: lambda${method.distill_coef}

hydra:
  sweeper:
    params:
      method.distill_coef: 0.01,0.05,0.1,0.5,1.0
      seed: 0
