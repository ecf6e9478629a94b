# The Pick aux task trained on its own as the main task (experiment=cpu_pick).
name: pick
env_id: FetchPick-v0
