defaults:
  - obs_schema
mode: depth
