defaults:
  - sim_schema
