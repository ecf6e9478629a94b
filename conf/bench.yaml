# auxdistill-bench: speed and memory, each measured beside its reference in the same run.
# Writes results/bench/<name>.json and prints a table. Not a test: numbers are not asserted.
name: ${hydra:runtime.choices.sim}
baseline_env: PickCube-v1
# Env steps/s of each task with state observations, and of the first task with a depth camera
# (depth_steps: 0 skips it; it needs a Vulkan renderer), each beside baseline_env: on CPU one
# physx_cpu instance each, all built first and stepped in turn (6 rounds, the order reversed
# every other round; resets count in the time), with sim=gpu one physx_cuda batch of gpu_batch
# sub-scenes per task.
env_steps: 600
depth_steps: 40
camera_size: 64
gpu_batch: 256
tasks: [FetchRearrange-v0, FetchPick-v0, FetchPlace-v0, FetchOpenFridge-v0, FetchOpenCabinet-v0,
        FetchPickFromFridge-v0]
# The multi-task env (main + 5 aux) and end-to-end training use these training overrides. On a GPU,
# e.g. sim=gpu "train_overrides=['scale=smoke','scale.envs_per_task=171','obs=depth','obs.camera_size=128','ppo.micro_batch_envs=128']"
# gives 6 x 171 = 1,026 sub-scenes with 128x128 depth.
train_overrides: ['scale=smoke', 'ppo.rollout_steps=32']
# The raw multi-task env and training (rollout + update) are timed in turn for train_rounds
# rounds of one rollout each, after one untimed round.
train_rounds: 6
# The kinematic twin (tasks/kinematic/, sim=kinematic), with sim=cpu only: its FetchRearrange-v0
# (make_multitask_env(..., sim_backend="kinematic"), auto-reset included) at twin_batch sub-envs and
# at the training run's env count, state, twin_steps batched steps each, beside one physx_cpu
# FetchRearrange-v0 instance (env_steps steps), all stepped in turn (6 rounds, the order reversed
# every other round); ratio target >= 20 at twin_batch. With depth_steps > 0 (a renderer), the
# twin's depth (camera_size, twin_depth_batch sub-envs, twin_depth_steps batched steps) beside
# physx_cpu's FetchRearrange-v0 depth (depth_steps), in turn. And training end to end on the twin
# (train_overrides + sim=kinematic), timed in turn with the physx_cpu training row above: ratio
# target >= 5. twin_steps: 0 skips every twin row.
twin_steps: 120
twin_batch: 256
twin_depth_steps: 12
twin_depth_batch: 64
# Then the multi-task env is rebuilt (reset with options={"rebuild": True}, what sim.rebuild_every
# does) rebuild_repeats times, against the seconds of one training update; 0 skips it.
rebuild_repeats: 2
# Update-phase cost of AuxDistill (5 aux tasks) against No-Distill: both on the toy env with the
# same layout and model (no simulation time), each updating on one rollout of its own, the two
# timed in turn (the order reversed every other round); median over update_repeats updates each,
# for each case (a name and training overrides applied after train_overrides: model, batch and
# sensor sizes; drop one with e.g. ~update_cases.depth_64).
update_repeats: 9
update_cases:
  smoke: []
  cpu_state: ['scale=cpu', 'ppo.rollout_steps=128']
  depth_64: ['scale=cpu', 'obs=depth', 'obs.camera_size=64', 'ppo.rollout_steps=16']
defaults:
  - bench_schema
  - sim: cpu
  - _self_
hydra:
  run:
    dir: results/bench/.hydra/${now:%Y%m%d-%H%M%S}
  job:
    chdir: false
