"""The batched multi-task environment (the contract of tasks/api.py): M sub-environments per task
for [main, aux_1, ..., aux_N], B = M * (N + 1) slots stepped together, slot b running task
b // M. Two backends: physx_cpu -> CpuPoolTaskEnv (a pool of worker processes, one env per slot,
shared-memory buffers), physx_cuda -> VectorTaskEnv (one env with B sub-scenes on the GPU).
A third, ``kinematic``, is a VectorTaskEnv over the world's batched kinematic twin (tasks/kinematic/).
Finished slots reset inside step(); `info["final_obs"]` holds their last observation.
docs/world.md ("The batched multi-task env") describes seeds, auto-reset and what a world env
must provide.

Modules: ``envspec`` (what is known about one env id: registration, world kwargs, horizon),
``adapters`` (raw obs -> contract obs), ``base`` (seeds, plan info, the shared base class),
``cpu_pool`` (the physx_cpu worker pool), ``vector`` (the single-batch / physx_cuda backend); this
package's ``make_multitask_env`` picks the backend and registers ``FetchMultiTask-v0``.
"""
from __future__ import annotations

import gymnasium as gym
import torch

from tasks.catalog import (DEFAULT_TARGET_FRAME, CONTRACT_OBS_MODES, MIX_ENV_ID, MULTITASK_ENV_ID, SAME_LIMIT,
                           SIM_BACKENDS, TASK_IDS)
from tasks.multitask.adapters import generic_contract_obs, resolve_obs_adapter
from tasks.multitask.base import PLAN_KEYS, BatchedBase, check_onehot, episode_seed
from tasks.multitask.cpu_pool import CpuPoolTaskEnv, WorkerError
from tasks.multitask.envspec import env_make_kwargs, import_registrations, simulates_with_sapien
from tasks.multitask.vector import VectorTaskEnv
from tasks.physx_gpu import require_physx_gpu

__all__ = ["MULTITASK_ENV_ID", "WORLD_MIX_ENV_ID", "OBS_MODES", "SIM_BACKENDS", "PLAN_KEYS",
           "WorkerError", "BatchedBase", "CpuPoolTaskEnv", "VectorTaskEnv",
           "episode_seed", "generic_contract_obs", "resolve_obs_adapter",
           "import_registrations", "env_make_kwargs", "make_multitask_env"]

WORLD_MIX_ENV_ID = MIX_ENV_ID
OBS_MODES = CONTRACT_OBS_MODES


def make_multitask_env(env_ids: list[str], envs_per_task: int, onehot_index: list[int] | None = None,
                       num_tasks_max: int = 8, obs_mode: str = "state", camera_size: int = 64,
                       split: str = "train", difficulty: str = "all", receptacles=None, kinds=None,
                       sim_backend: str = "physx_cpu", num_workers: int = 2, seed: int = 0,
                       force_threshold: float | None = None, skill_force_threshold: float | None | str = SAME_LIMIT,
                       target_frame: str = DEFAULT_TARGET_FRAME,
                       world_kwargs: dict | None = None, env_kwargs: dict | None = None,
                       device: str | None = None):
    """Build the batched multi-task env for tasks ``env_ids = [main, aux_1, ..., aux_N]``.

    ``onehot_index``: one entry per task (default ``range(len(env_ids))``). ``force_threshold``: the
    main tasks' contact force limit in N (None: none), ``skill_force_threshold`` the skills' (default:
    the same; tasks.catalog.force_kind says which is which). ``world_kwargs``: the
    world's rules (``arm_step``, ``release_rule``, ``open_reward``, ``rest_pose``, ``self_collision``,
    ``open_grasp_rule``, ``force_rule``, ``handle_hold``, ``base_motion``), passed to world envs only.
    ``env_kwargs``: extra constructor kwargs for
    every env; a value that is a dict under a task's env id applies to that task only. ``device``:
    torch device of the returned tensors (default: "cpu" on physx_cpu, the env's device on
    physx_cuda; the twin's on kinematic). Returns a :class:`CpuPoolTaskEnv` or :class:`VectorTaskEnv` (physx_cuda, kinematic).
    """
    if isinstance(env_ids, str):
        env_ids = [env_ids]
    env_ids = list(env_ids) if env_ids is not None else []
    if not env_ids:
        raise ValueError("the task list is empty: give at least the main task's env id")
    if isinstance(envs_per_task, bool) or int(envs_per_task) != envs_per_task or envs_per_task < 1:
        raise ValueError(f"envs_per_task={envs_per_task!r} must be an integer >= 1")
    if obs_mode not in OBS_MODES:
        raise ValueError(f"obs_mode={obs_mode!r} is not one of {OBS_MODES}")
    sim_backend = {"cpu": "physx_cpu", "gpu": "physx_cuda", "cuda": "physx_cuda"}.get(sim_backend, sim_backend)
    if sim_backend not in SIM_BACKENDS:
        raise ValueError(f"sim_backend={sim_backend!r} is not one of {SIM_BACKENDS}")
    if int(num_workers) < 1:
        raise ValueError(f"num_workers={num_workers} must be >= 1")
    if onehot_index is None:
        onehot_index = list(range(len(env_ids)))
    check_onehot(list(onehot_index), len(env_ids), num_tasks_max)
    import_registrations()
    unknown = [e for e in env_ids if e not in gym.registry or e == MULTITASK_ENV_ID]
    if unknown:
        hint = [e for e in unknown if e in TASK_IDS]
        msg = f"unknown env ids {unknown}"
        if hint:
            msg += f" ({hint} are in tasks.catalog but not registered: is the world env importable?)"
        raise ValueError(msg)
    env_kwargs = dict(env_kwargs or {})
    kwargs = {e: env_make_kwargs(e, 1, sim_backend, obs_mode, camera_size, split, difficulty, receptacles,
                                 force_threshold, target_frame, env_kwargs, kinds, world_kwargs,
                                 skill_force_threshold)
              for e in dict.fromkeys(env_ids)}
    if sim_backend == "kinematic":
        from tasks.kinematic.vector import make_kinematic_env
        return make_kinematic_env(env_ids, int(envs_per_task), onehot_index, num_tasks_max, kwargs, seed=seed,
                                  device=device or "cpu")
    if sim_backend == "physx_cpu":
        return CpuPoolTaskEnv(env_ids, int(envs_per_task), onehot_index, num_tasks_max, kwargs,
                              num_workers=num_workers, seed=seed, device=device or "cpu")
    if any(simulates_with_sapien(e) for e in env_ids):
        require_physx_gpu()  # one clear error, not a hang in SAPIEN's first-use download
    gpu = torch.device(device).index if device is not None else None
    if gpu is not None:  # simulate and render on that GPU (ManiSkill's "cuda" is SAPIEN's first GPU)
        for kw in kwargs.values():
            kw["sim_backend"] = f"physx_cuda:{gpu}"
            kw.setdefault("render_backend", f"sapien_cuda:{gpu}")
    env = VectorTaskEnv(env_ids, int(envs_per_task), onehot_index, num_tasks_max, kwargs, seed=seed)
    if device is not None:
        want = torch.device(device)
        if want.type != env.device.type or (want.index is not None and want != env.device):
            env.close()
            raise ValueError(f"device={device} differs from the {sim_backend} env's device {env.device}")
    return env


def _make_from_gym(tasks: list[str], envs_per_task: int, **kwargs):
    return make_multitask_env(tasks, envs_per_task, **kwargs)


if MULTITASK_ENV_ID not in gym.registry:
    gym.register(MULTITASK_ENV_ID, entry_point="tasks.multitask:_make_from_gym",
                 disable_env_checker=True, order_enforce=False)
