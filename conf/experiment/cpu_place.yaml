# @package _global_
# The learning benchmark of Place alone: the setup of experiment=cpu_pick with this task.
defaults:
  - cpu_pick
  - override /task: place
