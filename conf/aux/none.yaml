defaults:
  - aux_schema
name: none
tasks: []
