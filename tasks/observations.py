"""Map the world's raw ManiSkill observations to the learner's contract keys (tasks/api.py).

`to_contract_obs(raw_obs, num_tasks_max=None) -> dict` accepts any of:
  - obs_mode "state": a flat tensor [B, 20 + K] (state first, then the task one-hot, K wide);
  - obs_mode "state_dict" or a camera mode: a dict with "extra" {"state", "task_onehot"} (and for
    camera modes "sensor_data"["fetch_head"] with "depth" [B, H, W, 1] int16 millimetres or float
    metres, and/or "rgb" [B, H, W, 3] uint8);
  - an already converted contract dict (returned as is).
It returns {"state": float32 [B, 20], "task_onehot": float32 [B, K]} plus "depth" float32
[B, 1, H, W] in metres and/or "rgb" uint8 [B, 3, H, W] when the camera provides them. Works on
batched tensors of any device; numpy arrays (e.g. from CPUGymWrapper) are converted to torch.
The CPU worker pool (tasks/multitask/) calls it on every observation it forwards.
"""
from __future__ import annotations

import math

import numpy as np
import torch

from tasks.catalog import STATE_DIM, TARGET_FRAMES
from tasks.layout import into_frame, wrap_angle

__all__ = ["CAMERA", "EGO", "STATE_DIM", "TARGETS", "depth_m_to_mm", "depth_mm_to_m", "obs_shapes", "restart_state",
           "to_contract_obs"]
# Parts of the state vector (tasks/api.py; built by FetchHomeEnv._get_obs_extra).
TARGETS = slice(0, 6)  # ee->object-start, ee->goal (3 each), in the target frame
# state[:, 6]: holding, 1 while the ee grasps anything (the object or a handle); [7:10] ee->rest; [10:17] arm
EGO = slice(17, 20)  # base egomotion since the episode start: dx, dy in the start frame, dyaw
CAMERA = "fetch_head"
INT16_MM = (-32768, 32767)  # the cameras' int16 depth range in millimetres (+-32.8 m)


def depth_mm_to_m(depth_mm: torch.Tensor) -> torch.Tensor:
    """Camera depth (integer millimetres) -> the contract's float32 metres."""
    return depth_mm.float() / 1000.0


def depth_m_to_mm(depth: torch.Tensor) -> torch.Tensor:
    """float metres -> int16 millimetres (rounded, clipped to the int16 range). Exact inverse of
    depth_mm_to_m on its outputs, so a camera's depth survives the round trip unchanged."""
    return torch.round(depth * 1000.0).clamp(*INT16_MM).to(torch.int16)


def _t(x):
    if isinstance(x, np.ndarray):
        x = torch.from_numpy(x)
    if x.ndim == 1:
        x = x[None]
    return x


def to_contract_obs(raw_obs, num_tasks_max: int | None = None) -> dict:
    if isinstance(raw_obs, (torch.Tensor, np.ndarray)):
        flat = _t(raw_obs).float()
        if flat.shape[-1] <= STATE_DIM:
            raise ValueError(f"flat state observation has {flat.shape[-1]} entries; expected {STATE_DIM} + one-hot")
        if num_tasks_max is not None and flat.shape[-1] != STATE_DIM + num_tasks_max:
            raise ValueError(f"flat observation has {flat.shape[-1]} entries, expected {STATE_DIM}+{num_tasks_max}")
        return {"state": flat[:, :STATE_DIM], "task_onehot": flat[:, STATE_DIM:]}
    if not isinstance(raw_obs, dict):
        raise TypeError(f"unsupported observation type {type(raw_obs).__name__}")
    if "task_onehot" in raw_obs and "extra" not in raw_obs:  # already in contract form
        return raw_obs
    if "extra" not in raw_obs:
        raise KeyError("observation dict has no 'extra' entry; is this a FetchHomeEnv observation?")
    out = {"state": _t(raw_obs["extra"]["state"]).float(), "task_onehot": _t(raw_obs["extra"]["task_onehot"]).float()}
    cam = raw_obs.get("sensor_data", {}).get(CAMERA)
    if cam is not None:
        if "depth" in cam:
            d = _t(cam["depth"]) if cam["depth"].ndim == 4 else _t(cam["depth"])[None]
            d = depth_mm_to_m(d) if not torch.is_floating_point(d) else d.float()
            out["depth"] = d.permute(0, 3, 1, 2).contiguous()
        if "rgb" in cam:
            r = _t(cam["rgb"]) if cam["rgb"].ndim == 4 else _t(cam["rgb"])[None]
            out["rgb"] = r[..., :3].to(torch.uint8).permute(0, 3, 1, 2).contiguous()
    return out


def restart_state(state: torch.Tensor, ego_at_restart: torch.Tensor, target_frame: str) -> torch.Tensor:
    """The state [B, STATE_DIM] as the world would give it had the episode started where the base
    stood when its egomotion read ego_at_restart [B, 3]: egomotion from that pose and, for
    target_frame "start", the target vectors in that pose's frame (for "ee" and "base" they are in
    the current ee / base frame already). An egomotion of zeros changes nothing. This is what a skill
    taking over mid-episode saw at the start of its own training episodes (M3)."""
    if target_frame not in TARGET_FRAMES:
        raise ValueError(f"target_frame={target_frame!r} must be 'ee', 'start' or 'base'")
    yaw0 = ego_at_restart[:, 2:3]
    c, s = torch.cos(yaw0), torch.sin(yaw0)
    out = state.clone()
    d = state[:, EGO] - ego_at_restart
    dx, dy = d[:, 0:1], d[:, 1:2]
    dyaw = d[:, 2:3]
    dyaw = torch.where((dyaw >= -math.pi) & (dyaw < math.pi), dyaw, wrap_angle(dyaw))  # in range: kept exact
    out[:, EGO] = torch.cat([*into_frame(dx, dy, c, s), dyaw], 1)
    if target_frame == "start":
        v = state[:, TARGETS].reshape(-1, 2, 3)
        vx, vy = v[..., 0], v[..., 1]
        out[:, TARGETS] = torch.stack([*into_frame(vx, vy, c, s), v[..., 2]], 2).reshape(-1, 6)
    return out


def obs_shapes(obs_mode: str, num_tasks_max: int, camera_size: int) -> dict:
    """Per-slot shapes of the contract observation for an obs_mode (for BatchedTaskEnv.obs_shapes)."""
    shapes = {"state": (STATE_DIM,), "task_onehot": (num_tasks_max,)}
    if obs_mode in ("depth", "rgb+depth", "rgbd"):
        shapes["depth"] = (1, camera_size, camera_size)
    if obs_mode in ("rgb", "rgb+depth", "rgbd"):
        shapes["rgb"] = (3, camera_size, camera_size)
    return shapes
