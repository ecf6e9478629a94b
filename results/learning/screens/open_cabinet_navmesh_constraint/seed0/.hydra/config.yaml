task:
  name: open_cabinet
  env_id: FetchOpenCabinet-v0
  split: train
  difficulty: all
  receptacles:
  - open
  - fridge
  - cabinet
  kinds:
  - plain
  - open_cabinet
  - open_fridge
  - closed_fridge
  - closed_cabinet
  eval_easy_hard:
  - 1
  - 2
  max_tasks: 8
aux:
  name: none
  tasks: []
method:
  name: monolithic
  distill_coef: 0.0
  distill_kl_reduction: mean
  train_aux_tasks: false
  curriculum_aux_fraction: 0.0
policy:
  visual_encoder: resnet_small
  visual_base_width: 16
  visual_feature_dim: 256
  hidden_size: 128
  num_layers: 2
  critic_hidden: 128
  init_log_std: -0.5
  prev_action_embed: 32
ppo:
  rollout_steps: 128
  epochs: 4
  num_minibatches: 2
  micro_batch_envs: null
  depth_storage: int16_mm
  clip: 0.2
  value_coef: 0.5
  entropy_coef: 0.001
  gamma_main: 0.99
  gamma_aux: 0.99
  gae_lambda: 0.95
  lr: 0.001
  lr_decay_horizon: 1.0
  max_grad_norm: 0.5
  normalize_advantage: true
  clip_value_loss: true
  popart_beta: 0.0003
sim:
  backend: physx_cpu
  num_workers: 2
  device: cpu
  force_threshold: 30000.0
  skill_force_threshold: 10000.0
  toy_env: false
  rebuild_every: 0
  train_backend: null
obs:
  mode: state
  camera_size: 64
  target_frame: base
  prev_action: false
world:
  arm_step: 0.05
  release_rule: habitat
  open_reward: reference
  rest_pose: forward
  self_collision: false
  open_grasp_rule: first_grasp
  force_rule: accumulated
  handle_hold: constraint
  base_motion: navmesh
scale:
  name: cpu_pick
  total_steps: 1000000
  envs_per_task: 8
  eval_episodes: 50
  eval_every: 0
  checkpoint_every: 10
  eval_envs: 2
  eval_record_episodes: 2
seed: 0
sweep: default
variant: ${method.name}
record_rerun: true
resume: auto
progress_bar: false
