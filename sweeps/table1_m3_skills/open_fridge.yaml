# @package _global_
# M3 skill: the open_fridge aux task trained alone as the main task.
task:
  name: open_fridge
  env_id: FetchOpenFridge-v0
