# Training entry point (auxdistill-train). Each group picks one file; the schema defaults live in
# auxdistill/config/schema.py and the group files state only what differs from them.
defaults:
  - train_schema
  - task: rearrange
  - aux: rearrange_all
  - method: auxdistill
  - policy: small
  - ppo: default
  - sim: cpu
  - obs: state
  - scale: cpu
  - experiment: null
  - override hydra/launcher: sequential  # Hydra's basic launcher, guarded (conf/hydra/launcher/)
  - _self_

hydra:
  # sweeps/*.yaml as config group `sweep` (+sweep=<name>); served by hydra_plugins/auxdistill_sweeps.
  searchpath:
    - auxdistill-sweeps://sweeps
  run:
    dir: results/runs/${sweep}/${variant}/seed${seed}/${now:%Y%m%d-%H%M%S}
  sweep:
    dir: results/${sweep}
    subdir: ${variant}/seed${seed}
  job:
    chdir: false
  # Records a job that raised as failed in its status.json and lists failed jobs after a multirun.
  callbacks:
    run_status:
      _target_: auxdistill.rundir.StatusCallback
