"""Aux task specs on the same world (issue 4 groundwork): reset, step, spawn constraints."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from tasks.specs import TASK_SPECS


@pytest.mark.parametrize("env_id", ["FetchPick-v0", "FetchPlace-v0", "FetchOpenFridge-v0", "FetchOpenCabinet-v0",
                                    "FetchPickFromFridge-v0"])
def test_aux_env_resets_and_steps(env_id):
    env = gym.make(env_id, num_envs=1, obs_mode="state", split="eval")
    obs, info = env.reset(seed=0)
    u = env.unwrapped
    base, obj = u.base_pose[0, :2], u.obj.pose.p[0, :2]
    if env_id == "FetchPick-v0":
        assert torch.linalg.norm(base - obj) >= 3.0 and not u.holding_obj[0]
    if env_id == "FetchPlace-v0":
        assert u.holding_obj[0] and torch.linalg.norm(u.ee_pos - u.obj.pose.p) < 0.15
        assert torch.linalg.norm(base - u.goal_pos[0, :2]) >= 3.0
    if env_id == "FetchPickFromFridge-v0":
        assert u.fridge_qpos[0] >= 1.22 and torch.linalg.norm(base - obj) <= 2.0
        assert u.current_episodes[0]["obj_receptacle"] == "fridge"
    if env_id == "FetchOpenFridge-v0":
        assert u.fridge_qpos[0] < 0.01
    if env_id == "FetchOpenCabinet-v0":
        assert u.drawer_qpos[0] < 0.01
    a = np.zeros(10, dtype=np.float32)
    a[9] = 1.0
    for _ in range(5):
        obs, r, term, trunc, info = env.step(a)
        assert torch.isfinite(r).all() and not info["success"][0]
    env.close()


def test_mixed_tasks_per_sub_scene_rejected_on_single_task_env():
    with pytest.raises(ValueError, match="runs only"):
        gym.make("FetchPick-v0", task_names=["place"])
    assert set(TASK_SPECS) >= {"rearrange", "pick", "place", "open_fridge", "open_cabinet", "pick_from_fridge"}
