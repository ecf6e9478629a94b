# The Open Cabinet aux task trained on its own as the main task (experiment=cpu_open_cabinet).
name: open_cabinet
env_id: FetchOpenCabinet-v0
