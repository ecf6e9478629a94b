defaults:
  - obs_schema
mode: rgb
