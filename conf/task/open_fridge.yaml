# The Open Fridge aux task trained on its own as the main task (experiment=cpu_open_fridge).
name: open_fridge
env_id: FetchOpenFridge-v0
