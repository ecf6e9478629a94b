# Main task only: every env runs the main task, no aux tasks, no distillation.
name: monolithic
distill_coef: 0.0
train_aux_tasks: false
