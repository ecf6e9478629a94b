# @package _global_
# The paper's budget and model: 475M steps, ResNet-50, 512-unit LSTM, 256x256 depth; for GPUs.
defaults:
  - override /policy: resnet50
  - override /obs: depth
  - override /sim: gpu
scale:
  name: paper
  total_steps: 475_000_000
  envs_per_task: 192
  eval_episodes: 300
  eval_every: 200
  checkpoint_every: 50
obs:
  camera_size: 256
