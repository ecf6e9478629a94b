# Parallel local jobs (Hydra's joblib launcher): `auxdistill-train -m hydra/launcher=parallel ...`.
# Each job is a separate process (loky). A job at scale=cpu itself runs sim.num_workers (2) env
# worker processes, so on an N-core machine n_jobs ~ N / sim.num_workers keeps the cores busy
# without oversubscribing them; override with hydra.launcher.n_jobs=<k>.
# A failing job does not stop the others: the trainer records it in its run directory's
# status.json and returns normally (see auxdistill/rundir.py).
defaults:
  - joblib

# Hydra's launcher, guarded: a job that cannot start fails alone (hydra_plugins/auxdistill_launchers).
_target_: hydra_plugins.auxdistill_launchers.launchers.GuardedJoblibLauncher

n_jobs: 2
