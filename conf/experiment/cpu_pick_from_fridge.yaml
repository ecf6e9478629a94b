# @package _global_
# The learning benchmark of Pick from Fridge alone: the setup of experiment=cpu_pick with this task.
defaults:
  - cpu_pick
  - override /task: pick_from_fridge
