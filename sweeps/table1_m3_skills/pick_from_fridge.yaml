# @package _global_
# M3 skill: the pick_from_fridge aux task trained alone as the main task.
task:
  name: pick_from_fridge
  env_id: FetchPickFromFridge-v0
