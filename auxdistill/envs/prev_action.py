"""The previous action as an observation (`obs.prev_action`): the setup the paper's numbers came
from feeds the policy's LSTM the action taken at the last step (docs/fidelity.md, row 7a).

PrevActionObs wraps any env of the tasks/api.py contract and adds the key "prev_action",
float32 [B, 10]: the action the slot took at the previous step, clipped to [-1, 1] as the world
applies it, and zero at the first step of every episode (after reset() and after an auto-reset
inside step()). info["final_obs"] gets the action that ended the episode, so a truncated
episode is bootstrapped from what the policy saw there. Everything else passes through,
state_dict() / load_state_dict() included: the wrapper keeps nothing that the next step's
observation does not overwrite (the runner's checkpoint holds the last observation itself)."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from tasks.api import ACTION_DIM

PREV_ACTION_KEY = "prev_action"


class PrevActionObs:
    def __init__(self, env):
        if PREV_ACTION_KEY in env.obs_shapes:
            raise ValueError(f"the env already observes {PREV_ACTION_KEY!r}")
        self.env = env
        self.obs_shapes = {**env.obs_shapes, PREV_ACTION_KEY: (ACTION_DIM,)}
        self._prev = torch.zeros(env.num_envs, ACTION_DIM, device=env.device)
        space = getattr(env, "observation_space", None)
        if isinstance(space, gym.spaces.Dict):
            self.observation_space = gym.spaces.Dict(
                {**space.spaces, PREV_ACTION_KEY: gym.spaces.Box(-1.0, 1.0, (env.num_envs, ACTION_DIM), np.float32)})

    def __getattr__(self, name):  # only called for what this wrapper does not define
        if name == "env":  # not set yet (copying, unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.env, name)

    def reset(self, *args, **kwargs):
        obs, info = self.env.reset(*args, **kwargs)
        self._prev.zero_()
        return self._with_prev(obs), info

    def step(self, action: torch.Tensor):
        taken = action.detach().to(self._prev.device, torch.float32).clamp(-1.0, 1.0)
        if taken.shape != self._prev.shape:
            raise ValueError(f"action must be {tuple(self._prev.shape)}, got {tuple(taken.shape)}")
        obs, reward, term, trunc, info = self.env.step(action)
        if "final_obs" in info:
            info["final_obs"] = {**info["final_obs"], PREV_ACTION_KEY: taken.clone()}
        self._prev = torch.where((term | trunc).view(-1, 1), torch.zeros_like(taken), taken)
        return self._with_prev(obs), reward, term, trunc, info

    def _with_prev(self, obs: dict) -> dict:
        return {**obs, PREV_ACTION_KEY: self._prev.clone()}
