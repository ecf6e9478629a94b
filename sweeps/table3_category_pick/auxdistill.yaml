# @package _global_
# Table 3's AuxDistill: distillation from coordinate pick with lambda = 0.5 (the paper's value).
defaults:
  - override /method: auxdistill
method:
  distill_coef: 0.5
