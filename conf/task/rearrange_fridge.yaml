# Table 2's distribution: easy episodes plus hard episodes with the object in the closed fridge.
defaults:
  - task_schema
name: rearrange_fridge
env_id: FetchRearrange-v0
receptacles: [open, fridge]
