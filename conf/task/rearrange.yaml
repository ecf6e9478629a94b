defaults:
  - task_schema
name: rearrange
env_id: FetchRearrange-v0
