# @package _global_
# M3 skill: the open_cabinet aux task trained alone as the main task.
task:
  name: open_cabinet
  env_id: FetchOpenCabinet-v0
