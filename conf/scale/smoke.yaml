# @package _global_
# Under 2 minutes on 2 CPU cores, still exercising every part of training.
scale:
  name: smoke
  total_steps: 1536
  envs_per_task: 2
  eval_episodes: 2
  eval_every: 2
  checkpoint_every: 1
ppo:
  rollout_steps: 32
policy:
  hidden_size: 32
  critic_hidden: 32
  visual_feature_dim: 64
