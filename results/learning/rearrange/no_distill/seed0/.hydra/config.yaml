task:
  name: rearrange
  env_id: FetchRearrange-v0
  split: train
  difficulty: easy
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
  name: rearrange_all
  tasks:
  - name: pick
    env_id: FetchPick-v0
    relevant_when:
      receptacle:
      - open
      picked:
      - false
      opened:
      - true
  - name: place
    env_id: FetchPlace-v0
    relevant_when:
      receptacle:
      - open
      - fridge
      - cabinet
      picked:
      - true
      opened:
      - false
      - true
  - name: open_fridge
    env_id: FetchOpenFridge-v0
    relevant_when:
      receptacle:
      - fridge
      picked:
      - false
      opened:
      - false
  - name: open_cabinet
    env_id: FetchOpenCabinet-v0
    relevant_when:
      receptacle:
      - cabinet
      picked:
      - false
      opened:
      - false
  - name: pick_from_fridge
    env_id: FetchPickFromFridge-v0
    relevant_when:
      receptacle:
      - fridge
      picked:
      - false
      opened:
      - true
method:
  name: no_distill
  distill_coef: 0.0
  distill_kl_reduction: mean
  train_aux_tasks: true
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
  gamma_main: 0.999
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
scale:
  name: cpu_rearrange
  total_steps: 5000000
  envs_per_task: 2
  eval_episodes: 20
  eval_every: 0
  checkpoint_every: 10
  eval_envs: 4
  eval_record_episodes: 2
seed: 0
sweep: default
variant: ${method.name}
record_rerun: true
resume: auto
progress_bar: false
