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
``episode_picked`` (its sticky plan_picked after the last step) are valid where ``episode_done``.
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
   ``receptacles`` (list or None), ``force_threshold`` (always passed; None disables),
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
"""
from __future__ import annotations

import atexit
import importlib
import mmap
import multiprocessing as mp
import os
import sys
import tempfile
import threading
import traceback
import warnings
import weakref
from multiprocessing.connection import wait as mp_wait
from typing import Callable

import gymnasium as gym
import numpy as np
import torch

from tasks.api import ACTION_DIM
from tasks.catalog import TASK_IDS
from tasks.observations import depth_mm_to_m, to_contract_obs

MULTITASK_ENV_ID = "FetchMultiTask-v0"
# The world env that hosts any mix of task specs, one per sub-scene (task_names=[...]).
WORLD_MIX_ENV_ID = "FetchHome-v0"
OBS_MODES = ("state", "depth", "rgb", "rgbd")
SIM_BACKENDS = ("physx_cpu", "physx_cuda")
# Imported in the parent before checking env ids (the world env registers its ids on import).
REGISTRATION_MODULES = ("mani_skill.envs", "tasks", "tasks.envs", "tasks.aux_tasks")
# info keys copied from the world env, with their dtype and the default where an env lacks them.
PLAN_KEYS = {
    "success": (np.bool_, False),
    "plan_receptacle": (np.int64, 0),
    "plan_picked": (np.bool_, False),
    "plan_opened": (np.bool_, False),
    "plan_holding": (np.bool_, False),
    "plan_stage": (np.int64, 0),
}
_TORCH_DTYPES = {np.dtype(np.bool_): torch.bool, np.dtype(np.int64): torch.long,
                 np.dtype(np.float32): torch.float32, np.dtype(np.uint8): torch.uint8}


class WorkerError(RuntimeError):
    """A worker process of the CPU pool crashed or raised."""


# ----------------------------------------------------------------------------------------------
# Seeds, registration, kwargs, adapters (shared by both backends and by the workers)
# ----------------------------------------------------------------------------------------------
def episode_seed(base_seed: int, slot: int, episode: int) -> int:
    """Seed of the ``episode``-th episode of slot ``slot`` under run seed ``base_seed``."""
    ss = np.random.SeedSequence([int(base_seed) % 2**63, int(slot), int(episode)])
    return int(ss.generate_state(1, np.uint32)[0] % 2**31)


def _import_registrations() -> None:
    for mod in REGISTRATION_MODULES:
        try:
            importlib.import_module(mod)
        except ImportError:
            pass
        except Exception as exc:  # a broken world module must not hide the other envs
            warnings.warn(f"importing {mod} to register its envs failed: {exc!r}")


def _entry_object(env_id: str):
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


def _env_module(env_id: str) -> str | None:
    obj = _entry_object(env_id)
    return getattr(obj, "__module__", None) if obj is not None else None


def _is_world(env_id: str) -> bool:
    """A world env (tasks/world.py): a catalog id or a class with a default task spec."""
    return env_id in TASK_IDS or getattr(_entry_object(env_id), "default_task", None) is not None


def _flag(env_id: str, name: str) -> bool:
    obj = _entry_object(env_id)
    val = getattr(obj, name, None)
    if val is None:
        return _is_world(env_id)
    return bool(val)


def _horizon(env_id: str) -> int | None:
    spec = gym.registry.get(env_id)
    return None if spec is None else spec.max_episode_steps


def _make_kwargs(env_id: str, num_envs: int, sim_backend: str, obs_mode: str, camera_size: int,
                 split: str, difficulty: str, receptacles, force_threshold, target_frame: str,
                 env_kwargs: dict) -> dict:
    # The learner trains on ManiSkill's normalized_dense reward, which for this world is the paper's
    # dense reward / 10 (FetchHomeEnv.compute_normalized_dense_reward). Logged returns are in those
    # units; PopArt and per-task advantage standardisation make the updates independent of the scale.
    kw = dict(num_envs=num_envs, sim_backend=sim_backend, obs_mode=obs_mode, reward_mode="normalized_dense")
    if _flag(env_id, "accepts_world_kwargs"):
        kw.update(camera_size=camera_size, split=split, difficulty=difficulty,
                  receptacles=None if receptacles is None else list(receptacles),
                  force_threshold=force_threshold, target_frame=target_frame)
    elif obs_mode != "state":
        kw["sensor_configs"] = dict(width=camera_size, height=camera_size)
    common = {k: v for k, v in env_kwargs.items() if not (k in gym.registry and isinstance(v, dict))}
    kw.update(common)
    kw.update(env_kwargs.get(env_id, {}) if isinstance(env_kwargs.get(env_id), dict) else {})
    return kw


_OBS_ADAPTERS: dict[str, Callable] = {}


def register_obs_adapter(env_id: str, fn: Callable) -> None:
    """Use ``fn(raw_obs) -> dict`` of contract keys for ``env_id`` (must be registered in each
    worker too: do it at import time of the module that defines the env)."""
    _OBS_ADAPTERS[env_id] = fn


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
        fn = _OBS_ADAPTERS.get(env_id)
    if fn is None and _is_world(env_id):
        fn = to_contract_obs
    if fn is None:
        fn = generic_contract_obs

    def adapt(raw):
        out = dict(fn(raw))
        out.pop("task_onehot", None)
        return out

    return adapt


def _np(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def _plan_info(info: dict, n: int) -> dict:
    """success + plan_* of an env's info as numpy [n] arrays (defaults where absent)."""
    out = {}
    for k, (dt, default) in PLAN_KEYS.items():
        v = info.get(k)
        out[k] = np.full(n, default, dtype=dt) if v is None else _np(v).reshape(n).astype(dt)
    return out


def _fit_action(action: torch.Tensor, dim: int) -> torch.Tensor:
    if dim == action.shape[-1]:
        return action
    if dim < action.shape[-1]:
        return action[..., :dim]
    pad = torch.zeros(*action.shape[:-1], dim - action.shape[-1], dtype=action.dtype, device=action.device)
    return torch.cat([action, pad], dim=-1)


def _merge_shapes(per_env: list[dict], env_ids: list[str]) -> dict:
    """key -> (per-slot shape, numpy dtype) common to all envs; 'state' is zero-padded to the
    widest env, any other mismatch is an error."""
    keys = set(per_env[0])
    for i, s in enumerate(per_env):
        if set(s) != keys:
            raise ValueError(f"obs keys differ between tasks: {env_ids[0]} gives {sorted(keys)}, "
                             f"{env_ids[i]} gives {sorted(s)}")
    merged = {}
    for k in sorted(keys):
        shapes = [tuple(s[k][0]) for s in per_env]
        dtype = np.dtype(per_env[0][k][1])
        if k == "state" and all(len(sh) == 1 for sh in shapes):
            merged[k] = ((max(sh[0] for sh in shapes),), dtype)
            continue
        if len(set(shapes)) != 1:
            raise ValueError(f"obs key {k!r} has different shapes across tasks: "
                             + ", ".join(f"{e}: {sh}" for e, sh in zip(env_ids, shapes)))
        merged[k] = (shapes[0], dtype)
    return merged


# ----------------------------------------------------------------------------------------------
# The part both backends share: ids, one-hot, episode statistics, spaces
# ----------------------------------------------------------------------------------------------
class _BatchedBase(gym.Env):
    metadata = {"render_modes": []}

    def _init_common(self, env_ids, envs_per_task, onehot_index, num_tasks_max, seed, device):
        self.env_ids = list(env_ids)
        self.envs_per_task = int(envs_per_task)
        self.num_envs = len(self.env_ids) * self.envs_per_task
        self.num_tasks_max = int(num_tasks_max)
        self.device = torch.device(device)
        self.task_index = torch.arange(len(self.env_ids)).repeat_interleave(self.envs_per_task).to(self.device)
        self._task_onehot_ids = torch.as_tensor(list(onehot_index), dtype=torch.long)
        self.onehot_index = self._task_onehot_ids[self.task_index.cpu()].to(self.device)
        self.slot_env_ids = [self.env_ids[i] for i in self.task_index.tolist()]
        self._base_seed = int(seed)
        self._episode = np.zeros(self.num_envs, dtype=np.int64)  # episodes started per slot
        self._seeded_once = False
        self._ep_return = torch.zeros(self.num_envs, dtype=torch.float64, device=self.device)
        self._ep_length = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.num_envs, ACTION_DIM), np.float32)

    def _set_obs_shapes(self, shapes: dict) -> None:
        """shapes: key -> (per-slot shape, numpy dtype), without task_onehot."""
        self._obs_layout = dict(shapes)
        self.obs_shapes = {k: tuple(v[0]) for k, v in shapes.items()}
        self.obs_shapes["task_onehot"] = (self.num_tasks_max,)
        spaces = {}
        for k, (sh, dt) in shapes.items():
            lo, hi = (0, 255) if dt == np.uint8 else (-np.inf, np.inf)
            spaces[k] = gym.spaces.Box(lo, hi, (self.num_envs, *sh), dt)
        spaces["task_onehot"] = gym.spaces.Box(0.0, 1.0, (self.num_envs, self.num_tasks_max), np.float32)
        self.observation_space = gym.spaces.Dict(spaces)

    def set_onehot_index(self, onehot_index_per_task) -> None:
        """Change the one-hot id shown for each task (e.g. the RL Curriculum's second stage)."""
        ids = torch.as_tensor(list(onehot_index_per_task), dtype=torch.long)
        _check_onehot(ids.tolist(), len(self.env_ids), self.num_tasks_max)
        self._task_onehot_ids = ids
        self.onehot_index = ids[self.task_index.cpu()].to(self.device)

    def _onehot(self) -> torch.Tensor:
        return torch.nn.functional.one_hot(self.onehot_index, self.num_tasks_max).float()

    def _reset_seeds(self, seed) -> list[int]:
        """Seeds of the episodes a full reset starts, advancing the per-slot counters."""
        if seed is not None:
            self._base_seed = int(seed)
            self._episode[:] = 0
        elif not self._seeded_once:
            self._episode[:] = 0
        self._seeded_once = True
        seeds = [episode_seed(self._base_seed, b, int(self._episode[b])) for b in range(self.num_envs)]
        self._episode += 1
        return seeds

    def _next_seed(self, slot: int) -> int:
        s = episode_seed(self._base_seed, slot, int(self._episode[slot]))
        self._episode[slot] += 1
        return s

    def _reset_info(self, plan: dict) -> dict:
        info = dict(plan)
        info["success"] = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        info.update(self._id_info())
        info["episode_done"] = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        info["episode_return"] = torch.zeros(self.num_envs, dtype=torch.float32, device=self.device)
        info["episode_length"] = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        info["episode_success"] = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        info["episode_picked"] = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        self._ep_return.zero_()
        self._ep_length.zero_()
        return info

    def _id_info(self) -> dict:
        return {"task_index": self.task_index.clone(), "onehot_index": self.onehot_index.clone()}

    def _episode_stats(self, reward, done, success, picked, info) -> None:
        self._ep_return += reward.to(torch.float64)
        self._ep_length += 1
        info["episode_done"] = done.clone()
        info["episode_return"] = torch.where(done, self._ep_return, 0.0).float()
        info["episode_length"] = torch.where(done, self._ep_length, 0)
        info["episode_success"] = done & success
        info["episode_picked"] = done & picked
        self._ep_return[done] = 0.0
        self._ep_length[done] = 0
        info.update(self._id_info())


def _check_onehot(ids, n_tasks, num_tasks_max):
    if len(ids) != n_tasks:
        raise ValueError(f"onehot_index has {len(ids)} entries for {n_tasks} tasks")
    bad = [i for i in ids if not 0 <= int(i) < num_tasks_max]
    if bad:
        raise ValueError(f"onehot_index {bad} out of range [0, num_tasks_max={num_tasks_max})")


# ----------------------------------------------------------------------------------------------
# CPU: worker pool with a shared-memory buffer
# ----------------------------------------------------------------------------------------------
_ALIGN = 64


def _layout(num_envs: int, obs: dict, num_workers: int) -> tuple[dict, int]:
    """name -> (offset, shape, dtype str) of every buffer, and the total size in bytes."""
    entries = [("action", (num_envs, ACTION_DIM), np.float32),
               ("reward", (num_envs,), np.float32),
               ("terminated", (num_envs,), np.bool_),
               ("truncated", (num_envs,), np.bool_),
               ("current_slot", (num_workers,), np.int64)]
    for k, (dt, _) in PLAN_KEYS.items():
        entries.append(("info/" + k, (num_envs,), dt))
    entries.append(("info/final_picked", (num_envs,), np.bool_))  # plan_picked after the step, before a reset
    for k, (sh, dt) in obs.items():
        entries.append(("obs/" + k, (num_envs, *sh), dt))
        entries.append(("final_obs/" + k, (num_envs, *sh), dt))
    layout, off = {}, 0
    for name, shape, dt in entries:
        dt = np.dtype(dt)
        layout[name] = (off, tuple(shape), dt.str)
        nbytes = int(np.prod(shape)) * dt.itemsize
        off += (nbytes + _ALIGN - 1) // _ALIGN * _ALIGN
    return layout, max(off, _ALIGN)


def _views(buf, layout: dict) -> dict:
    return {name: np.ndarray(shape, dtype=np.dtype(dt), buffer=buf, offset=off)
            for name, (off, shape, dt) in layout.items()}


def _worker_main(worker_idx: int, conn, slot_specs: list, modules: list) -> None:
    """Body of one worker process. slot_specs: [(slot, env_id, make_kwargs)]."""
    envs, adapters, act_dims, views, mm = [], [], [], None, None
    state = {"slot": -1, "env_id": None}
    try:
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        torch.set_num_threads(1)
        for m in modules:
            if m == "*":
                _import_registrations()
            else:
                importlib.import_module(m)
        shapes = []
        for slot, env_id, kw in slot_specs:
            state.update(slot=slot, env_id=env_id)
            env = gym.make(env_id, **kw)
            envs.append(env)
            adapter = resolve_obs_adapter(env, env_id)
            adapters.append(adapter)
            space = getattr(env.unwrapped, "single_action_space", None) or env.action_space
            act_dims.append(int(np.prod(space.shape[-1:])))
            raw = getattr(env.unwrapped, "_init_raw_obs", None)  # ManiSkill keeps its first obs
            if raw is None:
                raw, _ = env.reset(seed=0)
            obs = adapter(raw)
            shapes.append({k: (tuple(_np(v).shape[1:]), _np(v).dtype.str) for k, v in obs.items()})
        conn.send(("ready", shapes))
    except BaseException:
        _send_error(conn, worker_idx, state, traceback.format_exc())
        return

    slots = [s[0] for s in slot_specs]
    env_ids = [s[1] for s in slot_specs]
    base_seed, episode = 0, {}

    def write_obs(prefix, j, raw):
        for k, v in adapters[j](raw).items():
            dst = views[prefix + k][slots[j]]
            a = _np(v)[0]
            if dst.shape != a.shape:  # 'state' narrower than the widest task: zero-pad
                dst[...] = 0
                dst[: a.shape[0]] = a
            else:
                dst[...] = a

    def write_plan(j, info, keys):
        p = _plan_info(info, 1)
        for k in keys:
            views["info/" + k][slots[j]] = p[k][0]

    plan_only = [k for k in PLAN_KEYS if k != "success"]
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError, KeyboardInterrupt):
            break
        cmd = msg[0]
        try:
            if cmd == "attach":
                path, layout = msg[1], msg[2]
                with open(path, "r+b") as f:
                    mm = mmap.mmap(f.fileno(), 0)
                views = _views(mm, layout)
                conn.send(("ok",))
            elif cmd == "reset":
                base_seed, episode = msg[1], dict(msg[2])  # slot -> seed of the episode to start
                for j, env in enumerate(envs):
                    state.update(slot=slots[j], env_id=env_ids[j])
                    views["current_slot"][worker_idx] = slots[j]
                    raw, info = env.reset(seed=episode[slots[j]][1])
                    episode[slots[j]] = episode[slots[j]][0] + 1
                    write_obs("obs/", j, raw)
                    write_plan(j, info, PLAN_KEYS)
                    views["info/success"][slots[j]] = False
                views["current_slot"][worker_idx] = -1
                conn.send(("ok",))
            elif cmd == "step":
                actions = torch.from_numpy(views["action"][slots].copy())
                for j, env in enumerate(envs):
                    b = slots[j]
                    state.update(slot=b, env_id=env_ids[j])
                    views["current_slot"][worker_idx] = b
                    raw, rew, term, trunc, info = env.step(_fit_action(actions[j : j + 1], act_dims[j]))
                    term, trunc = bool(_np(term).reshape(-1)[0]), bool(_np(trunc).reshape(-1)[0])
                    views["reward"][b] = float(_np(rew).reshape(-1)[0])
                    views["terminated"][b], views["truncated"][b] = term, trunc
                    p = _plan_info(info, 1)
                    views["info/success"][b] = p["success"][0]
                    views["info/final_picked"][b] = p["plan_picked"][0]  # before a reset replaces it
                    if term or trunc:
                        write_obs("final_obs/", j, raw)
                        seed = episode_seed(base_seed, b, episode[b])
                        episode[b] += 1
                        raw, info = env.reset(seed=seed)
                    write_obs("obs/", j, raw)
                    write_plan(j, info, plan_only)
                views["current_slot"][worker_idx] = -1
                conn.send(("ok",))
            elif cmd == "close":
                break
            else:
                raise ValueError(f"unknown command {cmd!r}")
        except BaseException:
            _send_error(conn, worker_idx, state, traceback.format_exc())
            break
    for env in envs:
        try:
            env.close()
        except Exception:
            pass
    views = None
    if mm is not None:
        try:
            mm.close()
        except BufferError:
            pass
    try:
        conn.close()
    except Exception:
        pass
    # Everything is released; skip the slow interpreter teardown of torch / SAPIEN (seconds).
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:
            pass
    os._exit(0)


def _send_error(conn, worker_idx, state, tb):
    try:
        conn.send(("error", state["slot"], state["env_id"], tb))
    except Exception:
        pass


class _PoolResources:
    """Everything close() must release; kept apart from the env so a finalizer can run it."""

    def __init__(self):
        self.procs: list = []
        self.conns: list = []
        self.mm = None
        self.path = None
        self.lock = threading.Lock()
        self.closed = False

    def shutdown(self) -> None:
        with self.lock:
            if self.closed:
                return
            self.closed = True
        for conn, proc in zip(self.conns, self.procs):
            if proc.is_alive():
                try:
                    conn.send(("close",))
                except Exception:
                    pass
        for proc in self.procs:
            proc.join(timeout=10)
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
                proc.join(timeout=5)
        for conn in self.conns:
            try:
                conn.close()
            except Exception:
                pass
        if self.path is not None and os.path.exists(self.path):
            try:
                os.unlink(self.path)
            except OSError:
                pass
        if self.mm is not None:
            try:
                self.mm.close()
            except BufferError:  # numpy views still alive; freed with them
                pass


_LIVE_POOLS: "weakref.WeakSet[_PoolResources]" = weakref.WeakSet()


@atexit.register
def _close_live_pools() -> None:
    for res in list(_LIVE_POOLS):
        res.shutdown()


def _ensure_standard_start_method() -> None:
    """A spawned child re-applies its parent's *global* start method before anything else. Inside
    a joblib/loky worker (Hydra's joblib launcher) that method is 'loky', which a plain child
    cannot load, so every env worker would die on start-up; fall back to 'spawn' there."""
    if mp.get_start_method(allow_none=True) not in (None, "spawn", "fork", "forkserver"):
        mp.set_start_method("spawn", force=True)


class CpuPoolTaskEnv(_BatchedBase):
    """physx_cpu backend: worker processes, each stepping its env instances in lockstep."""

    def __init__(self, env_ids, envs_per_task, onehot_index, num_tasks_max, make_kwargs: dict,
                 num_workers=2, seed=0, device="cpu", start_method="spawn", startup_timeout=600.0):
        self._init_common(env_ids, envs_per_task, onehot_index, num_tasks_max, seed, device)
        self.num_workers = max(1, min(int(num_workers), self.num_envs))
        self._res = _PoolResources()
        self._finalizer = weakref.finalize(self, self._res.shutdown)
        _LIVE_POOLS.add(self._res)
        self._broken = None
        self._worker_slots = [list(range(w, self.num_envs, self.num_workers)) for w in range(self.num_workers)]
        _ensure_standard_start_method()
        ctx = mp.get_context(start_method)
        try:
            for w, slots in enumerate(self._worker_slots):
                mods = []  # the modules defining the envs (importing them registers the ids)
                for b in slots:
                    m = _env_module(self.slot_env_ids[b]) or "*"  # "*": unknown, import the usual ones
                    if m not in mods:
                        mods.append(m)
                specs = [(b, self.slot_env_ids[b], make_kwargs[self.slot_env_ids[b]]) for b in slots]
                parent, child = ctx.Pipe()
                proc = ctx.Process(target=_worker_main, args=(w, child, specs, mods),
                                   name=f"multitask-worker-{w}", daemon=True)
                proc.start()
                child.close()
                self._res.procs.append(proc)
                self._res.conns.append(parent)
            replies = self._gather(timeout=startup_timeout)
            per_slot = {}
            for w, (_, shapes) in enumerate(replies):
                for b, s in zip(self._worker_slots[w], shapes):
                    per_slot[b] = s
            merged = _merge_shapes([per_slot[b] for b in range(self.num_envs)], self.slot_env_ids)
            self._set_obs_shapes(merged)
            layout, size = _layout(self.num_envs, merged, self.num_workers)
            fd, path = tempfile.mkstemp(prefix="auxdistill-multitask-",
                                        dir="/dev/shm" if os.path.isdir("/dev/shm") else None)
            self._res.path = path
            os.ftruncate(fd, size)
            self._res.mm = mmap.mmap(fd, size)
            os.close(fd)
            self._buf = _views(self._res.mm, layout)
            self._buf["current_slot"][:] = -1
            for conn in self._res.conns:
                conn.send(("attach", path, layout))
            self._gather()
            os.unlink(path)  # every worker has it mapped; nothing is left behind on a crash
            self._res.path = None
        except BaseException:
            self.close()
            raise

    # -- worker communication ------------------------------------------------------------------
    def _gather(self, timeout: float | None = None) -> list:
        """Wait for one reply from every worker; raise WorkerError on a crash or an error."""
        conns, procs = self._res.conns, self._res.procs
        replies: list = [None] * len(conns)
        pending = set(range(len(conns)))
        errors = []
        while pending:
            waitables = [conns[w] for w in pending] + [procs[w].sentinel for w in pending]
            ready = mp_wait(waitables, timeout=timeout)
            if not ready:
                self._fail(f"no reply from workers {sorted(pending)} within {timeout} s")
            for w in list(pending):
                got = conns[w] in ready or procs[w].sentinel in ready
                if not got:
                    continue
                try:
                    if conns[w].poll():
                        msg = conns[w].recv()
                    else:
                        raise EOFError
                except (EOFError, OSError):
                    procs[w].join(timeout=1)
                    errors.append(self._crash_message(w))
                    pending.discard(w)
                    continue
                pending.discard(w)
                if msg[0] == "error":
                    _, slot, env_id, tb = msg
                    where = f"slot {slot} ({env_id})" if slot is not None and slot >= 0 else "start-up"
                    errors.append(f"worker {w} (pid {procs[w].pid}) raised in {where}:\n{tb}")
                else:
                    replies[w] = msg
        if errors:
            self._fail("\n".join(errors))
        return replies

    def _roundtrip(self, msgs: list) -> list:
        """Send one command to each worker and collect the replies. An interruption half-way
        (e.g. KeyboardInterrupt) leaves replies in flight, so the pool is closed then."""
        try:
            for conn, msg in zip(self._res.conns, msgs):
                conn.send(msg)
            return self._gather()
        except WorkerError:
            raise
        except BaseException as exc:
            self._broken = f"interrupted during a command ({type(exc).__name__})"
            self.close()
            raise

    def _crash_message(self, w: int) -> str:
        proc = self._res.procs[w]
        slot = -1
        if getattr(self, "_buf", None) is not None:
            slot = int(self._buf["current_slot"][w])
        hosted = ", ".join(f"slot {b}: {self.slot_env_ids[b]}" for b in self._worker_slots[w])
        where = f" while stepping slot {slot} ({self.slot_env_ids[slot]})" if slot >= 0 else ""
        return (f"worker {w} (pid {proc.pid}) died with exit code {proc.exitcode}{where}; "
                f"it hosted [{hosted}]")

    def _fail(self, message: str):
        self._broken = message
        self.close()
        raise WorkerError(message)

    def _check(self):
        if self._broken is not None:
            raise WorkerError(f"the multi-task env is unusable after an earlier failure: {self._broken}")
        if self._res.closed:
            raise RuntimeError("the multi-task env is closed")

    def _obs_from(self, prefix: str) -> dict:
        obs = {}
        for k in self._obs_layout:
            obs[k] = torch.from_numpy(self._buf[prefix + k].copy()).to(self.device)
        obs["task_onehot"] = self._onehot()
        return obs

    def _plan(self) -> dict:
        return {k: torch.from_numpy(self._buf["info/" + k].copy()).to(self.device)
                for k in PLAN_KEYS if k != "success"}

    # -- contract --------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        self._check()
        seeds = self._reset_seeds(seed)
        msgs = [("reset", self._base_seed, {b: (int(self._episode[b]) - 1, seeds[b]) for b in slots})
                for slots in self._worker_slots]  # slot -> (index of the episode started, its seed)
        self._roundtrip(msgs)
        return self._obs_from("obs/"), self._reset_info(self._plan())

    def step(self, action):
        self._check()
        a = torch.as_tensor(action, dtype=torch.float32).detach().cpu()
        if a.shape != (self.num_envs, ACTION_DIM):
            raise ValueError(f"action shape {tuple(a.shape)} != ({self.num_envs}, {ACTION_DIM})")
        self._buf["action"][...] = a.clamp(-1.0, 1.0).numpy()
        self._roundtrip([("step",)] * self.num_workers)
        reward = torch.from_numpy(self._buf["reward"].copy()).to(self.device)
        term = torch.from_numpy(self._buf["terminated"].copy()).to(self.device)
        trunc = torch.from_numpy(self._buf["truncated"].copy()).to(self.device)
        success = torch.from_numpy(self._buf["info/success"].copy()).to(self.device)
        done = term | trunc
        self._episode += done.cpu().numpy().astype(np.int64)
        final_picked = torch.from_numpy(self._buf["info/final_picked"].copy()).to(self.device)
        info = self._plan()
        info["success"] = success
        info["final_obs"] = self._obs_from("final_obs/")
        self._episode_stats(reward, done, success, final_picked, info)
        return self._obs_from("obs/"), reward, term, trunc, info

    def close(self) -> None:
        self._buf = None
        self._res.shutdown()

    @property
    def worker_pids(self) -> list[int]:
        return [p.pid for p in self._res.procs]

    @property
    def worker_processes(self) -> list:
        return list(self._res.procs)


# ----------------------------------------------------------------------------------------------
# GPU (or any single batched env): one env with num_envs = B sub-scenes
# ----------------------------------------------------------------------------------------------
class VectorTaskEnv(_BatchedBase):
    """One batched env (physx_cuda on the GPU) whose sub-scene b runs the task of slot b."""

    def __init__(self, env_ids, envs_per_task, onehot_index, num_tasks_max, make_kwargs: dict,
                 seed=0, env=None):
        env_ids = list(env_ids)
        main = env_ids[0]
        B = len(env_ids) * int(envs_per_task)
        if env is None:
            kw = dict(make_kwargs[main])
            kw["num_envs"] = B
            slot_ids = [env_ids[i // int(envs_per_task)] for i in range(B)]
            if len(set(env_ids)) > 1:
                specs = [getattr(_entry_object(e), "default_task", None) for e in slot_ids]
                if all(sp is not None for sp in specs) and WORLD_MIX_ENV_ID in gym.registry:
                    # the world's task-mix env, or the one the main env's class names (mix_env_id)
                    main, kw["task_names"] = getattr(_entry_object(main), "mix_env_id", None) or WORLD_MIX_ENV_ID, specs
                elif _flag(main, "accepts_scene_tasks"):
                    kw["scene_tasks"] = slot_ids
                else:
                    raise ValueError(f"{main} cannot host other tasks in its sub-scenes (neither a world "
                                     f"env with default_task nor scene_tasks support); the "
                                     f"{kw.get('sim_backend')} path needs one env for the whole task mix")
            horizons = [_horizon(e) for e in env_ids]
            known = [h for h in horizons if h is not None]
            if known:
                kw["max_episode_steps"] = max(known)
            env = gym.make(main, **kw)
        self.env = env
        base = env.unwrapped
        dev = getattr(base, "device", torch.device("cpu"))
        self._init_common(env_ids, envs_per_task, onehot_index, num_tasks_max, seed, dev)
        if getattr(base, "num_envs", B) != self.num_envs:
            raise ValueError(f"env has {base.num_envs} sub-scenes, expected {self.num_envs}")
        self._adapter = resolve_obs_adapter(env, main)
        space = getattr(base, "single_action_space", None) or env.action_space
        self._act_dim = int(space.shape[-1])
        hz = [_horizon(e) for e in env_ids]
        self._horizon = torch.tensor([hz[i] if hz[i] is not None else 2**62 for i in self.task_index.tolist()],
                                     dtype=torch.long, device=self.device)
        self._t = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self._seeds = [0] * self.num_envs
        raw, _ = env.reset(seed=0)
        self._set_obs_shapes(self._shapes(self._adapter(raw)))

    def _shapes(self, obs):
        return {k: (tuple(v.shape[1:]), np.dtype(str(v.dtype).replace("torch.", "")) if v.dtype != torch.bool
                    else np.dtype(np.bool_)) for k, v in obs.items()}

    def _contract(self, raw) -> dict:
        obs = {k: torch.as_tensor(v).to(self.device) for k, v in self._adapter(raw).items()}
        obs["task_onehot"] = self._onehot()
        return obs

    def _plan_t(self, info) -> dict:
        out = {}
        for k, (dt, default) in PLAN_KEYS.items():
            v = info.get(k)
            tdt = _TORCH_DTYPES[np.dtype(dt)]
            out[k] = (torch.full((self.num_envs,), default, dtype=tdt, device=self.device) if v is None
                      else torch.as_tensor(v).to(self.device).reshape(self.num_envs).to(tdt))
        return out

    def reset(self, seed: int | None = None, options: dict | None = None):
        self._seeds = self._reset_seeds(seed)
        raw, info = self.env.reset(seed=list(self._seeds))
        self._t.zero_()
        plan = self._plan_t(info)
        plan.pop("success")
        return self._contract(raw), self._reset_info(plan)

    def step(self, action):
        a = torch.as_tensor(action, dtype=torch.float32, device=self.device)
        if a.shape != (self.num_envs, ACTION_DIM):
            raise ValueError(f"action shape {tuple(a.shape)} != ({self.num_envs}, {ACTION_DIM})")
        raw, reward, term, trunc, info = self.env.step(_fit_action(a.clamp(-1.0, 1.0), self._act_dim))
        self._t += 1
        reward = torch.as_tensor(reward, device=self.device).reshape(self.num_envs).float()
        term = torch.as_tensor(term, device=self.device).reshape(self.num_envs).bool()
        trunc = torch.as_tensor(trunc, device=self.device).reshape(self.num_envs).bool() | (self._t >= self._horizon)
        plan = self._plan_t(info)
        success = plan.pop("success")
        final_picked = plan["plan_picked"].clone()  # before the auto-reset below replaces it
        obs = self._contract(raw)
        done = term | trunc
        out_info = {}
        if bool(done.any()):
            final_obs = {k: v.clone() for k, v in obs.items()}
            idx = torch.nonzero(done).flatten()
            raw, rinfo = self._reset_slots(idx)
            self._t[idx] = 0
            obs = self._contract(raw)
            rplan = self._plan_t(rinfo)
            for k in plan:
                plan[k] = torch.where(done, rplan[k], plan[k])
        else:
            final_obs = obs
        out_info.update(plan)
        out_info["success"] = success
        out_info["final_obs"] = final_obs
        self._episode_stats(reward, done, success, final_picked, out_info)
        return obs, reward, term, trunc, out_info

    def _reset_slots(self, idx: torch.Tensor):
        """Reset the sub-scenes idx with their next episode seeds. ManiSkill's reset(seed=[B seeds])
        rebuilds the numpy RNGs of all B sub-scenes, twice (over 0.1 ms each, so a third of a second
        per step at B = 2,048), so for a ManiSkill env only the reset ones are re-seeded here and
        torch's RNG is seeded as ManiSkill would (from the first reset sub-scene's seed)."""
        slots = idx.tolist()
        for b in slots:
            self._seeds[b] = self._next_seed(b)
        base = self.env.unwrapped
        if getattr(base, "_batched_episode_rng", None) is None or getattr(base, "_episode_seed", None) is None:
            return self.env.reset(seed=list(self._seeds), options=dict(env_idx=idx))
        seeds = [self._seeds[b] for b in slots]
        base._episode_seed[slots] = seeds
        base._batched_episode_rng[slots] = [np.random.RandomState(s) for s in seeds]
        base._episode_rng = base._batched_episode_rng[0]  # as ManiSkill keeps it (older tasks use it)
        with torch.random.fork_rng(devices=[self.device] if self.device.type == "cuda" else []):
            torch.manual_seed(seeds[0])
            return self.env.reset(options=dict(env_idx=idx))

    def close(self) -> None:
        if self.env is not None:
            self.env.close()
            self.env = None


# ----------------------------------------------------------------------------------------------
# Public constructor and gym registration
# ----------------------------------------------------------------------------------------------
def make_multitask_env(env_ids: list[str], envs_per_task: int, onehot_index: list[int] | None = None,
                       num_tasks_max: int = 8, obs_mode: str = "state", camera_size: int = 64,
                       split: str = "train", difficulty: str = "all", receptacles=None,
                       sim_backend: str = "physx_cpu", num_workers: int = 2, seed: int = 0,
                       force_threshold: float | None = None, target_frame: str = "start",
                       env_kwargs: dict | None = None, device: str | None = None):
    """Build the batched multi-task env for tasks ``env_ids = [main, aux_1, ..., aux_N]``.

    ``onehot_index``: one entry per task (default ``range(len(env_ids))``). ``env_kwargs``: extra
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
    _check_onehot(list(onehot_index), len(env_ids), num_tasks_max)
    _import_registrations()
    unknown = [e for e in env_ids if e not in gym.registry or e == MULTITASK_ENV_ID]
    if unknown:
        hint = [e for e in unknown if e in TASK_IDS]
        msg = f"unknown env ids {unknown}"
        if hint:
            msg += f" ({hint} are in tasks.catalog but not registered: is the world env importable?)"
        raise ValueError(msg)
    env_kwargs = dict(env_kwargs or {})
    kwargs = {e: _make_kwargs(e, 1, sim_backend, obs_mode, camera_size, split, difficulty, receptacles,
                              force_threshold, target_frame, env_kwargs) for e in dict.fromkeys(env_ids)}
    if sim_backend == "physx_cpu":
        return CpuPoolTaskEnv(env_ids, int(envs_per_task), onehot_index, num_tasks_max, kwargs,
                              num_workers=num_workers, seed=seed, device=device or "cpu")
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
