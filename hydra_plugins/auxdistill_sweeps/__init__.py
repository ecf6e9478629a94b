"""Hydra plugin package of auxdistill: serves the top-level sweeps/ directory as config group
`sweep` (see sweeps_source.py)."""
