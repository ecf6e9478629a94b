"""Scripted privileged controllers ("oracles") of the world's tasks: they read the simulator's
state and output the policy's 10-D action. rearrange.py holds the Rearrange oracle and its
building blocks, aux.py the aux tasks' plans on top of them."""
from tasks.scripted.rearrange import RearrangeOracle, make_oracle, run_episode

__all__ = ["RearrangeOracle", "make_oracle", "run_episode"]
