# PPO settings for short CPU budgets (1e5 - 1e6 steps): more epochs, larger lr and grad-norm
# limit than the paper's (which suit its 475M-step budget). Measured on the toy Pick twin:
# 60% training success at 40k steps with these, none at 70k with the paper's.
epochs: 4
lr: 1.0e-3
max_grad_norm: 0.5
