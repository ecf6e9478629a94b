# Category Pick (Table 3): the coordinate pick twin is always relevant (w = 1).
name: coordinate_pick
tasks:
  - name: coordinate_pick
    env_id: FetchCoordinatePick-v0
