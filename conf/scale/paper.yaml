# @package _global_
# The paper's budget and model: 475M steps, ResNet-50, 512-unit LSTM, 256x256 depth; for GPUs.
defaults:
  - override /policy: resnet50
  - override /obs: depth
  - override /sim: gpu
scale:
  name: paper
  total_steps: 475_000_000  # lr decays to 0 at the end, as the main text says (the appendix decays
                            # over 500M steps: add ppo.lr_decay_horizon=1.0526 for that reading)
  # The paper: "24 environment workers parallelized across 8 GPUs across 6 tasks", Habitat's
  # environments per GPU process (its Category Pick setup: "16 environment workers with 8
  # environments for each" task), so 24 x 8 = 192 envs in all, 32 per task, 24,576 steps per
  # update (about 19,300 updates in 475M steps). More envs per task speed a GPU up but mean
  # proportionally fewer, larger updates at the same lr and epochs: another optimisation than
  # the paper's. Per process: under torchrun on 8 GPUs, scale.envs_per_task=4 is the paper's.
  envs_per_task: 32
  eval_episodes: 300
  eval_envs: 50  # 300 episodes in waves of 50 (evaluation runs fixed episode lists in waves)
  eval_every: 200
  checkpoint_every: 50
obs:
  camera_size: 256
ppo:
  # A minibatch here is 96 envs x 128 steps of 256x256 depth. Backprop through ResNet-50 keeps
  # 58.6 MiB of activations per image (scripts/activation_memory.py scale=paper), ~7.3 GiB per env
  # sequence, so the update runs in passes of 2 envs (~15 GiB) beside the 3 GiB rollout
  # (depth as int16 mm; ppo.depth_storage).
  micro_batch_envs: 2
