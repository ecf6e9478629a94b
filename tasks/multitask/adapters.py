"""Raw batched observations -> the contract keys of tasks/api.py, per env (see
tasks/multitask/__init__.py, point 3 of what the world env provides)."""
from __future__ import annotations

from typing import Callable

import torch

from tasks.multitask.envspec import is_world_env
from tasks.observations import depth_mm_to_m, to_contract_obs


def _flat_leaves(x, out: list) -> None:
    if isinstance(x, dict):
        for k in x:
            if k not in ("sensor_data", "sensor_param"):
                _flat_leaves(x[k], out)
    else:
        t = torch.as_tensor(x)
        out.append(t.reshape(t.shape[0], -1).float())


def generic_contract_obs(raw) -> dict:
    """Fallback for stock ManiSkill envs: flattened state, first camera's depth (m) and rgb."""
    if not isinstance(raw, dict):
        t = torch.as_tensor(raw)
        return {"state": t.reshape(t.shape[0], -1).float()}
    leaves: list = []
    _flat_leaves(raw, leaves)
    out = {}
    if leaves:
        out["state"] = torch.cat(leaves, dim=1)
    cams = raw.get("sensor_data", {})
    if cams:
        cam = cams[next(iter(cams))]
        if "depth" in cam:
            out["depth"] = depth_mm_to_m(torch.as_tensor(cam["depth"]).permute(0, 3, 1, 2))
        if "rgb" in cam:
            out["rgb"] = torch.as_tensor(cam["rgb"]).permute(0, 3, 1, 2).to(torch.uint8)
    return out


def resolve_obs_adapter(env, env_id: str) -> Callable:
    """The raw-obs -> contract-obs function for one env instance (see module docstring).
    Whatever it returns, "task_onehot" is dropped: the multi-task env adds its own."""
    fn = getattr(env.unwrapped, "contract_obs", None)
    if not callable(fn):
        fn = None
    if fn is None and is_world_env(env_id):
        fn = to_contract_obs
    if fn is None:
        fn = generic_contract_obs

    def adapt(raw):
        out = dict(fn(raw))
        out.pop("task_onehot", None)
        return out

    return adapt

