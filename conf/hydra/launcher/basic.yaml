# Hydra's basic launcher (jobs one after another in this process), guarded: a job that cannot
# start (an unwritable job folder) fails alone and the others run; the multirun exits 1 when any
# job failed (hydra_plugins/auxdistill_launchers). This file shadows Hydra's own `basic`.
_target_: hydra_plugins.auxdistill_launchers.launchers.GuardedBasicLauncher
