# The world's kinematic twin (tasks/kinematic/): one batched torch env, no physics engine, state
# observations only (obs.mode=state). envs_per_task stays with the scale (conf/scale/).
backend: kinematic
num_workers: 1
device: cpu
