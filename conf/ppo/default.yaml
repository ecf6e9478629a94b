# The paper's PPO settings are the schema defaults.
