# The Place aux task trained on its own as the main task (experiment=cpu_place).
name: place
env_id: FetchPlace-v0
