# The world's kinematic twin (tasks/kinematic/): one batched torch env, no physics engine, state or
# ray-cast depth observations (obs=state / obs=depth; no colour renderer, so not obs=rgb / rgbd). envs_per_task stays with the scale (conf/scale/).
backend: kinematic
num_workers: 1
device: cpu
