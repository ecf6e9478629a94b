defaults:
  - sim_schema
backend: physx_cuda
num_workers: 1
device: cuda
