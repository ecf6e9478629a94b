"""The physx_cpu backend: a pool of worker processes, each stepping its single-env instances in
lockstep, with all per-step data in one shared-memory buffer (see tasks/multitask/__init__.py)."""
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
import weakref
from multiprocessing.connection import wait as mp_wait

import gymnasium as gym
import numpy as np
import torch

from tasks.api import ACTION_DIM
from tasks.multitask.adapters import resolve_obs_adapter
from tasks.multitask.base import (FINAL_FLAGS, PLAN_KEYS, BatchedBase, episode_seed, fit_action, plan_info_numpy,
                                  to_numpy)
from tasks.multitask.envspec import env_module, import_registrations


class WorkerError(RuntimeError):
    """A worker process of the CPU pool crashed or raised."""


def merge_shapes(per_env: list[dict], env_ids: list[str]) -> dict:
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


_ALIGN = 64


def _layout(num_envs: int, obs: dict, num_workers: int) -> tuple[dict, int]:
    """name -> (offset, shape, dtype str) of every buffer, and the total size in bytes."""
    entries = [("action", (num_envs, ACTION_DIM), np.float32),
               ("reward", (num_envs,), np.float32),
               ("terminated", (num_envs,), np.bool_),
               ("truncated", (num_envs,), np.bool_),
               ("current_slot", (num_workers,), np.int64)]
    for k, (dt, _) in PLAN_KEYS.items():
        if k != "success":  # the step's success is a final/ flag
            entries.append(("info/" + k, (num_envs,), dt))
    for k, (dt, *_) in FINAL_FLAGS.items():  # the step's flags, before a reset replaces the slot's state
        entries.append(("final/" + k, (num_envs,), dt))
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
                import_registrations()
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
            shapes.append({k: (tuple(to_numpy(v).shape[1:]), to_numpy(v).dtype.str) for k, v in obs.items()})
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
            a = to_numpy(v)[0]
            if dst.shape != a.shape:  # 'state' narrower than the widest task: zero-pad
                dst[...] = 0
                dst[: a.shape[0]] = a
            else:
                dst[...] = a

    def write_plan(j, info, keys):
        p = plan_info_numpy(info, 1)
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
                # slot -> (number of the episode started, its seed, its episode_index or None)
                base_seed, episode = msg[1], dict(msg[2])
                for j, env in enumerate(envs):
                    state.update(slot=slots[j], env_id=env_ids[j])
                    views["current_slot"][worker_idx] = slots[j]
                    _, seed, index = episode[slots[j]]
                    raw, info = env.reset(seed=seed, options=None if index is None else {"episode_index": [index]})
                    episode[slots[j]] = episode[slots[j]][0] + 1
                    write_obs("obs/", j, raw)
                    write_plan(j, info, plan_only)
                views["current_slot"][worker_idx] = -1
                conn.send(("ok",))
            elif cmd == "step":
                actions = torch.from_numpy(views["action"][slots].copy())
                for j, env in enumerate(envs):
                    b = slots[j]
                    state.update(slot=b, env_id=env_ids[j])
                    views["current_slot"][worker_idx] = b
                    raw, rew, term, trunc, info = env.step(fit_action(actions[j : j + 1], act_dims[j]))
                    term, trunc = bool(to_numpy(term).reshape(-1)[0]), bool(to_numpy(trunc).reshape(-1)[0])
                    views["reward"][b] = float(to_numpy(rew).reshape(-1)[0])
                    views["terminated"][b], views["truncated"][b] = term, trunc
                    for k, v in plan_info_numpy(info, 1, FINAL_FLAGS).items():
                        views["final/" + k][b] = v[0]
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


class CpuPoolTaskEnv(BatchedBase):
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
                    m = env_module(self.slot_env_ids[b]) or "*"  # "*": unknown, import the usual ones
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
            merged = merge_shapes([per_slot[b] for b in range(self.num_envs)], self.slot_env_ids)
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
        index = self._episode_index(options)
        seeds = self._reset_seeds(seed)
        per_slot = {b: (int(self._episode[b]) - 1, seeds[b], None if index is None else index[b])
                    for b in range(self.num_envs)}
        msgs = [("reset", self._base_seed, {b: per_slot[b] for b in slots}) for slots in self._worker_slots]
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
        done = term | trunc
        self._episode += done.cpu().numpy().astype(np.int64)
        final = {k: torch.from_numpy(self._buf["final/" + k].copy()).to(self.device) for k in FINAL_FLAGS}
        info = self._plan()
        info["success"] = final["success"]
        info["final_obs"] = self._obs_from("final_obs/")
        self._episode_stats(reward, done, final, info)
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

