# Slurm cluster (Hydra's submitit launcher): `auxdistill-train -m hydra/launcher=slurm
#   hydra.launcher.partition=<partition> [hydra.launcher.account=<account>] +sweep=<name> scale=paper`.
# Each job of the sweep is one array task with the resources below: one GPU (the physx_cuda env
# batch and the learner share it, sim=gpu), 16 CPU cores, 64 GB. 48 h per allocation; a job that
# hits the time limit is re-queued up to 3 times and resumes from checkpoints/last.pt (resume=auto),
# so a 475M-step run may span several allocations. Logs: <sweep dir>/.submitit/<job id>/.
# Override any field on the command line, e.g. hydra.launcher.timeout_min=1440
# hydra.launcher.gpus_per_node=1 hydra.launcher.constraint=h100.
defaults:
  - submitit_slurm

# Hydra's launcher, guarded: a job that cannot start fails alone (hydra_plugins/auxdistill_launchers).
_target_: hydra_plugins.auxdistill_launchers.launchers.GuardedSlurmLauncher

partition: null            # your cluster's GPU partition (required on most clusters)
account: null
qos: null
constraint: null
timeout_min: 2880          # 48 h per allocation
max_num_timeout: 3         # re-queues after a timeout (the run resumes from its checkpoint)
nodes: 1
tasks_per_node: 1
gpus_per_node: 1
cpus_per_task: 16
mem_gb: 64
array_parallelism: 64      # jobs of one sweep running at the same time
signal_delay_s: 300        # SIGUSR1 this long before the limit: time to write a checkpoint
setup: null                # shell lines run before the job, e.g. ["source .venv/bin/activate"]
