defaults:
  - method_schema
name: auxdistill
