backend: physx_cuda
num_workers: 1
device: cuda
# The batch builds its scenes once; a rebuild every 50 updates (6.5M env steps at 1,024 sub-scenes
# x 128 steps) lets every sub-scene see other layouts and objects. Its cost on a GPU is not yet
# measured (scripts/device_check.sh times one rebuild).
rebuild_every: 50
