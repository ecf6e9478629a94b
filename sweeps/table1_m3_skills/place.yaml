# @package _global_
# M3 skill: the place aux task trained alone as the main task.
task:
  name: place
  env_id: FetchPlace-v0
