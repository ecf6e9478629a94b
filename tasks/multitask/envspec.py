"""What the multi-task env knows about one env id: the module that registers it, whether it is a
world env (tasks/world/) or takes the world's keyword arguments, its registered horizon, and the
keyword arguments it is built with."""
from __future__ import annotations

import importlib

import gymnasium as gym

from tasks.catalog import SAME_LIMIT, TASK_IDS


def import_registrations() -> None:
    """ManiSkill's own env ids and the world's, registered (before env ids are checked)."""
    import mani_skill.envs  # noqa: F401  (registers ManiSkill's ids on import)

    from tasks.world_envs import register_world_envs

    register_world_envs()


def entry_object(env_id: str):
    """The env class (or factory) behind a registered id, or None."""
    try:
        from mani_skill.utils.registration import REGISTERED_ENVS
        if env_id in REGISTERED_ENVS:
            return REGISTERED_ENVS[env_id].cls
    except ImportError:  # pragma: no cover
        pass
    spec = gym.registry.get(env_id)
    if spec is None:
        return None
    ep = spec.entry_point
    if isinstance(ep, str):
        mod, _, attr = ep.partition(":")
        try:
            return getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError):
            return None
    return ep


def simulates_with_sapien(env_id: str) -> bool:
    """A ManiSkill env (ours or stock): on physx_cuda it needs SAPIEN's GPU physics."""
    from mani_skill.envs.sapien_env import BaseEnv

    obj = entry_object(env_id)
    return isinstance(obj, type) and issubclass(obj, BaseEnv)


def env_module(env_id: str) -> str | None:
    obj = entry_object(env_id)
    return getattr(obj, "__module__", None) if obj is not None else None


def is_world_env(env_id: str) -> bool:
    """A world env (tasks/world/): a catalog id or a class with a default task spec."""
    return env_id in TASK_IDS or getattr(entry_object(env_id), "default_task", None) is not None


def env_flag(env_id: str, name: str) -> bool:
    obj = entry_object(env_id)
    val = getattr(obj, name, None)
    if val is None:
        return is_world_env(env_id)
    return bool(val)


def registered_horizon(env_id: str) -> int | None:
    spec = gym.registry.get(env_id)
    return None if spec is None else spec.max_episode_steps


def env_make_kwargs(env_id: str, num_envs: int, sim_backend: str, obs_mode: str, camera_size: int,
                    split: str, difficulty: str, receptacles, force_threshold, target_frame: str,
                    env_kwargs: dict, kinds=None, world_kwargs: dict | None = None,
                    skill_force_threshold=SAME_LIMIT) -> dict:
    # The learner trains on ManiSkill's normalized_dense reward, which for this world is the paper's
    # dense reward / 10 (FetchHomeEnv.compute_normalized_dense_reward). Logged returns are in those
    # units; PopArt and per-task advantage standardisation make the updates independent of the scale.
    kw = dict(num_envs=num_envs, sim_backend=sim_backend, obs_mode=obs_mode, reward_mode="normalized_dense")
    if env_flag(env_id, "accepts_world_kwargs"):
        kw.update(camera_size=camera_size, split=split, difficulty=difficulty,
                  receptacles=None if receptacles is None else list(receptacles),
                  force_threshold=force_threshold, skill_force_threshold=skill_force_threshold,
                  target_frame=target_frame)
        if kinds is not None:
            kw["kinds"] = list(kinds)
        kw.update(world_kwargs or {})
    elif obs_mode != "state":
        kw["sensor_configs"] = dict(width=camera_size, height=camera_size)
    common = {k: v for k, v in env_kwargs.items() if not (k in gym.registry and isinstance(v, dict))}
    kw.update(common)
    kw.update(env_kwargs.get(env_id, {}) if isinstance(env_kwargs.get(env_id), dict) else {})
    return kw

