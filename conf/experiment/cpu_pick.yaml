# @package _global_
# The Pick aux task learned on its own with state observations on CPU.
defaults:
  - override /task: pick
  - override /aux: none
  - override /method: monolithic
