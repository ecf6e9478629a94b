# @package _global_
# M3 skill: the pick aux task trained alone as the main task.
task:
  name: pick
  env_id: FetchPick-v0
