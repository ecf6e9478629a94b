# The Pick from Fridge aux task trained on its own as the main task (experiment=cpu_pick_from_fridge).
name: pick_from_fridge
env_id: FetchPickFromFridge-v0
