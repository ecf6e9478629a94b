"""Environments the learner steps: the factory over tasks.multitask and the toy test env."""
from auxdistill.envs.factory import TaskLayout, make_env

__all__ = ["TaskLayout", "make_env"]
