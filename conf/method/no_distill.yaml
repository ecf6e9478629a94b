name: no_distill
distill_coef: 0.0
