"""Hydra plugin package of auxdistill: launchers that keep a multirun going when a job cannot
even start and record every failed job for the exit status (auxdistill/multirun.py)."""
