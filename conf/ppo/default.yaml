# The paper's PPO settings are the schema defaults.
defaults:
  - ppo_schema
