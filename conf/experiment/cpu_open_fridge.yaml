# @package _global_
# The learning benchmark of Open Fridge alone: the setup of experiment=cpu_pick with this task.
defaults:
  - cpu_pick
  - override /task: open_fridge
