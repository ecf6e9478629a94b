# The default launcher: jobs one after another in this process (Hydra's basic launcher), guarded:
# a job that cannot start (an unwritable job folder) fails alone and the others run; the multirun
# exits 1 when any job failed (hydra_plugins/auxdistill_launchers). hydra/launcher=basic is
# Hydra's own, unguarded.
_target_: hydra_plugins.auxdistill_launchers.launchers.GuardedBasicLauncher
