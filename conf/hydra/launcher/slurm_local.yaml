# The submitit code path of hydra/launcher=slurm without a cluster (Hydra's submitit_local):
# each job runs as a local subprocess managed by submitit, with its logs in
# <sweep dir>/.submitit/<job id>/. For testing a sweep before sending it to Slurm:
#   auxdistill-train -m hydra/launcher=slurm_local +sweep=table4_lambda scale=smoke
defaults:
  - submitit_local

# Hydra's launcher, guarded: a job that cannot start fails alone (hydra_plugins/auxdistill_launchers).
_target_: hydra_plugins.auxdistill_launchers.launchers.GuardedLocalLauncher

timeout_min: 60
gpus_per_node: 0
cpus_per_task: 2
nodes: 1
tasks_per_node: 1
