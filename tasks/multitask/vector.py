"""The single-batch backend (physx_cuda on the GPU, or any batched env): one env whose sub-scene b
runs the task of slot b, with per-task truncation and partial auto-reset."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from tasks.api import ACTION_DIM, rebuild_option
from tasks.catalog import MIX_ENV_ID
from tasks.multitask.adapters import resolve_obs_adapter
from tasks.multitask.base import FINAL_FLAGS, PLAN_KEYS, BatchedBase, episode_seed, fit_action
from tasks.multitask.envspec import entry_object, env_flag, registered_horizon

TORCH_DTYPES = {np.dtype(np.bool_): torch.bool, np.dtype(np.int64): torch.long,
                 np.dtype(np.float32): torch.float32, np.dtype(np.uint8): torch.uint8}


class VectorTaskEnv(BatchedBase):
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
                specs = [getattr(entry_object(e), "default_task", None) for e in slot_ids]
                if all(sp is not None for sp in specs) and MIX_ENV_ID in gym.registry:
                    # the world's task-mix env, or the one the main env's class names (mix_env_id)
                    main, kw["task_names"] = getattr(entry_object(main), "mix_env_id", None) or MIX_ENV_ID, specs
                elif env_flag(main, "accepts_scene_tasks"):
                    kw["scene_tasks"] = slot_ids
                else:
                    raise ValueError(f"{main} cannot host other tasks in its sub-scenes (neither a world "
                                     f"env with default_task nor scene_tasks support); the "
                                     f"{kw.get('sim_backend')} path needs one env for the whole task mix")
            horizons = [registered_horizon(e) for e in env_ids]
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
        hz = [registered_horizon(e) for e in env_ids]
        self._horizon = torch.tensor([hz[i] if hz[i] is not None else 2**62 for i in self.task_index.tolist()],
                                     dtype=torch.long, device=self.device)
        self._t = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self._seeds = [0] * self.num_envs
        if getattr(base, "reconfiguration_freq", None) == 0:
            # A batch that builds its scenes once (the GPU's) was built by ManiSkill with fixed
            # seeds, so every run, rank and stage would start on the same layouts and objects:
            # build them again from this env's seed (the start of the slots' episode seeds).
            raw, _ = env.reset(seed=[episode_seed(self._base_seed, b, 0) for b in range(self.num_envs)],
                               options={"reconfigure": True})
        else:
            raw, _ = env.reset(seed=0)
        self._set_obs_shapes(self._shapes(self._adapter(raw)))

    def _shapes(self, obs):
        return {k: (tuple(v.shape[1:]), np.dtype(str(v.dtype).replace("torch.", "")) if v.dtype != torch.bool
                    else np.dtype(np.bool_)) for k, v in obs.items()}

    def _contract(self, raw) -> dict:
        obs = {k: torch.as_tensor(v).to(self.device) for k, v in self._adapter(raw).items()}
        obs["task_onehot"] = self._onehot()
        return obs

    def _plan_t(self, info, keys: dict = PLAN_KEYS) -> dict:
        out = {}
        for k, (dt, default, *_) in keys.items():
            v = info.get(k)
            tdt = TORCH_DTYPES[np.dtype(dt)]
            out[k] = (torch.full((self.num_envs,), default, dtype=tdt, device=self.device) if v is None
                      else torch.as_tensor(v).to(self.device).reshape(self.num_envs).to(tdt))
        return out

    def reset(self, seed: int | None = None, options: dict | None = None):
        index = self._episode_index(options)
        self._seeds = self._reset_seeds(seed)
        world_options = {} if index is None else {"episode_index": index}
        if rebuild_option(options):  # ManiSkill's reconfigure: every sub-scene is built anew
            world_options["reconfigure"] = True
        raw, info = self.env.reset(seed=list(self._seeds), options=world_options or None)
        self._t.zero_()
        plan = self._plan_t(info)
        plan.pop("success")
        return self._contract(raw), self._reset_info(plan)

    def step(self, action):
        a = torch.as_tensor(action, dtype=torch.float32, device=self.device)
        if a.shape != (self.num_envs, ACTION_DIM):
            raise ValueError(f"action shape {tuple(a.shape)} != ({self.num_envs}, {ACTION_DIM})")
        raw, reward, term, trunc, info = self.env.step(fit_action(a.clamp(-1.0, 1.0), self._act_dim))
        self._t += 1
        reward = torch.as_tensor(reward, device=self.device).reshape(self.num_envs).float()
        term = torch.as_tensor(term, device=self.device).reshape(self.num_envs).bool()
        trunc = torch.as_tensor(trunc, device=self.device).reshape(self.num_envs).bool() | (self._t >= self._horizon)
        plan = self._plan_t(info)
        del plan["success"]  # the step's, in final: not a state of the returned obs
        # copies: the env may reuse its info tensors in the auto-reset below
        final = {k: v.clone() for k, v in self._plan_t(info, FINAL_FLAGS).items()}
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
        out_info["success"] = final["success"]
        out_info["final_obs"] = final_obs
        self._episode_stats(reward, done, final, out_info)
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

