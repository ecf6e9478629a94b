"""What both backends share: episode seeds, plan info, action fitting, and the base class that
holds the slot ids, one-hot ids, episode statistics and spaces."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from tasks.api import ACTION_DIM, episode_index_option
from tasks.multitask.envspec import env_flag

# info keys copied from the world env, with their dtype and the default where an env lacks them.
PLAN_KEYS = {
    "success": (np.bool_, False),
    "plan_receptacle": (np.int64, 0),
    "plan_picked": (np.bool_, False),
    "plan_opened": (np.bool_, False),
    "plan_holding": (np.bool_, False),
    "plan_stage": (np.int64, 0),
    "ee_at_rest": (np.bool_, False),
    "receptacle_open": (np.bool_, False),
}
# Flags of the step just taken that become the episode's outcome where it ends, read before an
# auto-reset replaces the slot's state: world-env info key -> (dtype, default, contract key).
FINAL_FLAGS = {
    "success": (np.bool_, False, "episode_success"),
    "plan_picked": (np.bool_, False, "episode_picked"),
    "plan_opened": (np.bool_, False, "episode_opened"),
    "fail": (np.bool_, False, "episode_failed"),
    "wrong_pick": (np.bool_, False, "episode_wrong_pick"),
    "released": (np.bool_, False, "episode_released"),
    "fail_force": (np.bool_, False, "episode_force"),
}


def episode_seed(base_seed: int, slot: int, episode: int) -> int:
    """Seed of the ``episode``-th episode of slot ``slot`` under run seed ``base_seed``."""
    ss = np.random.SeedSequence([int(base_seed) % 2**63, int(slot), int(episode)])
    return int(ss.generate_state(1, np.uint32)[0] % 2**31)


def to_numpy(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def plan_info_numpy(info: dict, n: int, keys: dict = PLAN_KEYS) -> dict:
    """The `keys` (name -> (dtype, default, ...)) of an env's info as numpy [n] arrays (defaults
    where absent); by default success + plan_*."""
    out = {}
    for k, (dt, default, *_) in keys.items():
        v = info.get(k)
        out[k] = np.full(n, default, dtype=dt) if v is None else to_numpy(v).reshape(n).astype(dt)
    return out


def fit_action(action: torch.Tensor, dim: int) -> torch.Tensor:
    if dim == action.shape[-1]:
        return action
    if dim < action.shape[-1]:
        return action[..., :dim]
    pad = torch.zeros(*action.shape[:-1], dim - action.shape[-1], dtype=action.dtype, device=action.device)
    return torch.cat([action, pad], dim=-1)


class BatchedBase(gym.Env):
    metadata = {"render_modes": []}

    def _init_common(self, env_ids, envs_per_task, onehot_index, num_tasks_max, seed, device):
        self.env_ids = list(env_ids)
        self.envs_per_task = int(envs_per_task)
        self.num_envs = len(self.env_ids) * self.envs_per_task
        self.num_tasks_max = int(num_tasks_max)
        self.device = torch.device(device)
        self.task_index = torch.arange(len(self.env_ids)).repeat_interleave(self.envs_per_task).to(self.device)
        self.onehot_index = torch.as_tensor(list(onehot_index), dtype=torch.long)[self.task_index.cpu()].to(self.device)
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

    def _episode_index(self, options: dict | None) -> list[int] | None:
        """tasks.api.episode_index_option, and every slot's env must keep a fixed episode list."""
        index = episode_index_option(options, self.num_envs, "the multi-task env")
        if index is None:
            return None
        refusing = sorted({e for e in self.slot_env_ids if not env_flag(e, "accepts_episode_index")})
        if refusing:
            raise ValueError(f"{refusing} take no episode_index (only world envs keep a fixed episode list)")
        return index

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
        for _, _, key in FINAL_FLAGS.values():
            info[key] = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        self._ep_return.zero_()
        self._ep_length.zero_()
        return info

    def _id_info(self) -> dict:
        return {"task_index": self.task_index.clone(), "onehot_index": self.onehot_index.clone()}

    def _episode_stats(self, reward, done, final: dict, info) -> None:
        """final: the FINAL_FLAGS of the step just taken (bool [B] each), before any auto-reset."""
        self._ep_return += reward.to(torch.float64)
        self._ep_length += 1
        info["episode_done"] = done.clone()
        info["episode_return"] = torch.where(done, self._ep_return, 0.0).float()
        info["episode_length"] = torch.where(done, self._ep_length, 0)
        for k, (_, _, key) in FINAL_FLAGS.items():
            info[key] = done & final[k]
        self._ep_return[done] = 0.0
        self._ep_length[done] = 0
        info.update(self._id_info())


def check_onehot(ids, n_tasks, num_tasks_max):
    if len(ids) != n_tasks:
        raise ValueError(f"onehot_index has {len(ids)} entries for {n_tasks} tasks")
    bad = [i for i in ids if not 0 <= int(i) < num_tasks_max]
    if bad:
        raise ValueError(f"onehot_index {bad} out of range [0, num_tasks_max={num_tasks_max})")

