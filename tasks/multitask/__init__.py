"""The batched multi-task environment: M sub-environments per task for [main, aux_1, ..., aux_N].

One object, following the contract of tasks/api.py (``BatchedTaskEnv``), steps all
B = M * (N + 1) slots together. Slot ``b`` runs task ``task_index[b] = b // M`` of the task list
(slots are task-major) and keeps that task through every reset. ``make_multitask_env`` takes one
one-hot id per task (default: the task's position); the env's ``onehot_index`` attribute is per
slot (``ids[task_index[b]]``); one-hot width ``num_tasks_max``; ``set_onehot_index`` changes it.

Two backends behind the same interface:

* ``physx_cpu`` -> :class:`CpuPoolTaskEnv`: a pool of ``num_workers`` worker processes started
  with the 'spawn' context (SAPIEN is not fork-safe once initialised). Slot ``b`` lives in worker
  ``b % num_workers`` (round-robin, so costly tasks spread over workers), each slot one
  ``gym.make(env_id, num_envs=1, sim_backend="physx_cpu", ...)`` instance. Workers step their
  instances in lockstep and auto-reset finished ones themselves. All per-step data (actions,
  obs, final obs, reward, flags, plan info) goes through one shared-memory buffer (a file in
  /dev/shm, unlinked as soon as every worker has mapped it, so nothing leaks even on a hard
  crash); the pipes carry only tiny command / acknowledgement messages. A worker that dies or
  raises turns into a :class:`WorkerError` naming the worker, its pid, and the slot and env id
  it was stepping. ``close()`` (also run on garbage collection and at interpreter exit) stops and
  joins every worker.
* ``physx_cuda`` -> :class:`VectorTaskEnv`: ONE env with ``num_envs = B`` sub-scenes on the GPU,
  tensors stay on its device. A single task: ``gym.make(env_id, num_envs=B)``. A mix of world
  tasks: ``gym.make("FetchHome-v0", num_envs=B, task_names=[spec name of slot b])``, the spec
  name being the ``default_task`` of each env id's class (tasks/envs.py); the world env gives each
  sub-scene that task's spawn, reward, success and termination. Other envs may instead accept
  ``scene_tasks=[env id of slot b]`` (class attribute ``accepts_scene_tasks = True``, as the test
  env does). Truncation at each task's own horizon (the
  ``max_episode_steps`` its id is registered with) is applied here, per slot, because ManiSkill's
  time limit is one number per env. ``VectorTaskEnv`` works with any batched env, so it is tested
  on CPU with the test env of tasks/testing.py.

Scripts that build the CPU pool need the usual ``if __name__ == "__main__":`` guard ('spawn'
re-imports the main module in each worker).

Auto-reset (both backends): finished slots (terminated | truncated) are reset inside ``step``;
the returned obs row is the new episode's first obs, ``info["final_obs"]`` holds the last obs of
the finished episode (rows of unfinished slots are stale / unspecified). ``success`` is the
success of the step just taken; ``plan_*`` describe the returned obs. ``episode_return``,
``episode_length``, ``episode_success`` (the success flag of the episode's last step) and
``episode_picked`` / ``episode_opened`` (its sticky plan_picked / plan_opened after the last
step), ``episode_failed`` and
``episode_wrong_pick`` (the world's fail / wrong_pick on the last step) are valid where
``episode_done``.
``info["task_index"]`` / ``info["onehot_index"]`` are also given.

Seeds: the k-th episode of slot b (k = 0 for the episode started by ``reset``) is reset with
``episode_seed(seed, b, k)``, so runs are reproducible and independent of the worker count.
``reset(seed=s)`` restarts the counters under base seed ``s``; ``reset()`` without a seed
continues them (first call: the constructor's seed). On the single-batch path every reset passes
the full per-sub-scene seed list (ManiSkill re-seeds its batched episode RNG from it; its torch
RNG follows sub-scene 0's seed), so it is reproducible but not bit-identical to the CPU pool for
ManiSkill envs (it is for the test env).

What the world env (tasks/, FetchRearrange-v0 and friends) is expected to provide
----------------------------------------------------------------------------------
1. Registration: its ids are registered in gymnasium (ManiSkill ``register_env``) once
   ``tasks.envs`` (or the module defining the env class) is imported. Workers import the module of the env
   class before ``gym.make``; the parent imports the modules in ``REGISTRATION_MODULES``.
2. Constructor kwargs: ``num_envs``, ``sim_backend``, ``obs_mode`` (one of the contract modes
   "state" / "depth" / "rgb" / "rgbd", passed as is), ``camera_size``, ``split``, ``difficulty``,
   ``receptacles`` (list or None), ``kinds`` (episode kinds, passed only when given), ``force_threshold`` (always passed; None disables),
   ``target_frame`` ("start" | "base"), and on GPU
   with mixed tasks ``task_names`` (FetchHome-v0, see above). Extra ``env_kwargs`` are passed
   through. A "world env" is a ``tasks.catalog.TASK_IDS`` id or a class with ``default_task``;
   other envs get the world kwargs only if their class (or entry point) sets
   ``accepts_world_kwargs = True``; stock ManiSkill envs get ``sensor_configs=dict(width=,
   height=)`` for camera modes instead.
3. Observation adapter, looked up per env in this order (:func:`resolve_obs_adapter`):
   ``env.unwrapped.contract_obs(raw_obs) -> dict`` (a method of the world env); an adapter
   registered with :func:`register_obs_adapter(env_id, fn)`; for world envs,
   ``tasks.observations.to_contract_obs(raw_obs)``; else :func:`generic_contract_obs` (flatten
   state, first camera's depth / rgb). The adapter maps the raw batched obs to the contract keys
   ("state" [n, S], "depth" [n, 1, H, W] float metres, "rgb" [n, 3, H, W] uint8,
   "target_onehot" [n, C]) with the batch dim first; a "task_onehot" it returns is dropped (the
   multi-task env adds its own, from ``onehot_index``).
4. ``info`` from ``reset`` and ``step`` carries ``success`` and the ``plan_*`` keys of tasks/api.py
   as [num_envs] tensors. Missing keys default to False / 0 (so stock ManiSkill envs work).
5. Actions: [B, 10] in [-1, 1]. An env with a smaller action space gets the first dims, a larger
   one zero-padding.

Modules: ``envspec`` (what is known about one env id: registration, world kwargs, horizon),
``adapters`` (raw obs -> contract obs), ``base`` (seeds, plan info, the shared base class),
``cpu_pool`` (the physx_cpu worker pool), ``vector`` (the single-batch / physx_cuda backend); this
package's ``make_multitask_env`` picks the backend and registers ``FetchMultiTask-v0``.
"""
from __future__ import annotations

import gymnasium as gym
import torch

from tasks.catalog import TASK_IDS
from tasks.multitask.adapters import generic_contract_obs, register_obs_adapter, resolve_obs_adapter
from tasks.multitask.base import PLAN_KEYS, BatchedBase, check_onehot, episode_seed
from tasks.multitask.cpu_pool import CpuPoolTaskEnv, WorkerError
from tasks.multitask.envspec import (REGISTRATION_MODULES, env_make_kwargs, import_registrations,
                                     simulates_with_sapien)
from tasks.multitask.vector import WORLD_MIX_ENV_ID, VectorTaskEnv
from tasks.physx_gpu import require_physx_gpu

__all__ = ["MULTITASK_ENV_ID", "WORLD_MIX_ENV_ID", "OBS_MODES", "SIM_BACKENDS", "PLAN_KEYS",
           "REGISTRATION_MODULES", "WorkerError", "BatchedBase", "CpuPoolTaskEnv", "VectorTaskEnv",
           "episode_seed", "register_obs_adapter", "generic_contract_obs", "resolve_obs_adapter",
           "import_registrations", "env_make_kwargs", "make_multitask_env"]

from tasks.catalog import MULTITASK_ENV_ID  # noqa: E402
OBS_MODES = ("state", "depth", "rgb", "rgbd")
SIM_BACKENDS = ("physx_cpu", "physx_cuda")


def make_multitask_env(env_ids: list[str], envs_per_task: int, onehot_index: list[int] | None = None,
                       num_tasks_max: int = 8, obs_mode: str = "state", camera_size: int = 64,
                       split: str = "train", difficulty: str = "all", receptacles=None, kinds=None,
                       sim_backend: str = "physx_cpu", num_workers: int = 2, seed: int = 0,
                       force_threshold: float | None = None, target_frame: str = "ee",
                       world_kwargs: dict | None = None, env_kwargs: dict | None = None,
                       device: str | None = None):
    """Build the batched multi-task env for tasks ``env_ids = [main, aux_1, ..., aux_N]``.

    ``onehot_index``: one entry per task (default ``range(len(env_ids))``). ``world_kwargs``: the
    world's rules (``arm_step``, ``release_rule``, ``open_reward``), passed to world envs only. ``env_kwargs``: extra
    constructor kwargs for every env; a value that is a dict under a task's env id applies to that
    task only. ``device``: torch device of the returned tensors (default: "cpu" on physx_cpu, the
    env's device on physx_cuda). Returns a :class:`CpuPoolTaskEnv` or :class:`VectorTaskEnv`.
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
                                 force_threshold, target_frame, env_kwargs, kinds, world_kwargs)
              for e in dict.fromkeys(env_ids)}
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
