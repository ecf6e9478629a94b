name: rearrange
env_id: FetchRearrange-v0
