defaults:
  - obs_schema
