"""A cheap, deterministic stand-in for the world env, used to test the multi-task pool.

It is a plain gymnasium env that mimics ManiSkill's batched interface (``num_envs`` sub-scenes,
torch tensors with a leading batch dim, ``reset(seed=int | list, options={"env_idx": ...})``
partial resets) and provides the hook the multi-task env looks for on a world env:
``env.unwrapped.contract_obs(raw_obs) -> dict`` of contract keys. Its ``info`` carries
``success`` and the ``plan_*`` keys of tasks/api.py.

Dynamics (per sub-scene, hand-computable): ``t`` counts the steps of the episode (0 after reset);
``x0`` ~ U(0, 1) is drawn from the episode seed. On step with action ``a``:
``t += 1``; ``reward = scale * (t + a[0])``; ``success = a[1] > 0.5``;
``fail = a[2] > 0.5 and not success`` (with ``wrong_pick = fail and a[3] > 0.5``, as Category
Pick's grip at a distractor); ``terminated = success or fail``; ``truncated = t >= horizon``. ``reset(options={"episode_index": [i per sub-scene]})`` starts
episode i of a fixed list instead: ``x0 = i / 1000``. Raw obs is ``[x0, t, scale, horizon]``
(float32); the contract
"state" is that vector, "depth" (if asked) is an image filled with ``x0 + t``.

Two registered variants play two different tasks: ``AuxDistillTestEnv-v0`` (horizon 5, scale 1)
and ``AuxDistillTestEnvB-v0`` (horizon 3, scale 2). ``scene_tasks=[env_id per sub-scene]`` gives
each sub-scene its own variant, as the world env does on GPU.

Test-only failure injection: ``crash_at_step=k`` makes the process exit hard (``os._exit``) at the
k-th step call, ``raise_at_step=k`` raises a RuntimeError there.
"""
from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import torch

TEST_ENV_ID = "AuxDistillTestEnv-v0"
TEST_ENV_B_ID = "AuxDistillTestEnvB-v0"
VARIANTS = {TEST_ENV_ID: (5, 1.0), TEST_ENV_B_ID: (3, 2.0)}  # env id -> (horizon, reward scale)
STATE_DIM = 4


class AuxDistillTestEnv(gym.Env):
    metadata = {"render_modes": []}
    # Hooks the multi-task env reads (see tasks/multitask/).
    accepts_world_kwargs = True  # takes split / difficulty / receptacles / camera_size / force_threshold
    accepts_scene_tasks = True  # takes scene_tasks=[env id per sub-scene]
    accepts_episode_index = True  # takes reset(options={"episode_index": [...]})

    def __init__(
        self,
        num_envs: int = 1,
        sim_backend: str = "physx_cpu",
        obs_mode: str = "state",
        camera_size: int = 8,
        variant: str = TEST_ENV_ID,
        scene_tasks: list[str] | None = None,
        split: str = "train",
        difficulty: str = "all",
        receptacles=None,
        force_threshold=None,
        crash_at_step: int | None = None,
        raise_at_step: int | None = None,
        **_ignored,
    ):
        self.num_envs = int(num_envs)
        self.sim_backend = sim_backend
        self.obs_mode = obs_mode
        self.camera_size = int(camera_size)
        self.split, self.difficulty, self.receptacles = split, difficulty, receptacles
        self.force_threshold = force_threshold
        tasks = list(scene_tasks) if scene_tasks is not None else [variant] * self.num_envs
        if len(tasks) != self.num_envs:
            raise ValueError(f"scene_tasks has {len(tasks)} entries for num_envs={self.num_envs}")
        for t in tasks:
            if t not in VARIANTS:
                raise ValueError(f"unknown test variant {t!r}")
        self.scene_tasks = tasks
        self.horizon = torch.tensor([VARIANTS[t][0] for t in tasks], dtype=torch.long)
        self.scale = torch.tensor([VARIANTS[t][1] for t in tasks], dtype=torch.float32)
        self.device = torch.device("cpu")
        self.crash_at_step, self.raise_at_step = crash_at_step, raise_at_step
        self._step_calls = 0
        self.t = torch.zeros(self.num_envs, dtype=torch.long)
        self.x0 = torch.zeros(self.num_envs, dtype=torch.float32)
        self.elapsed_steps = self.t
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (10,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.num_envs, 10), np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self.num_envs, STATE_DIM), np.float32)
        self._main_rng = np.random.RandomState(2022)

    # -- the hook the multi-task env calls ------------------------------------------------------
    def contract_obs(self, raw: torch.Tensor) -> dict:
        out = {"state": raw.float()}
        if self.obs_mode in ("depth", "rgbd"):
            v = (raw[:, 0] + raw[:, 1]).view(-1, 1, 1, 1)
            out["depth"] = v.expand(-1, 1, self.camera_size, self.camera_size).contiguous()
        if self.obs_mode in ("rgb", "rgbd"):
            v = (raw[:, 1] % 256).to(torch.uint8).view(-1, 1, 1, 1)
            out["rgb"] = v.expand(-1, 3, self.camera_size, self.camera_size).contiguous()
        return out

    # -- batched ManiSkill-like interface -------------------------------------------------------
    def _obs(self) -> torch.Tensor:
        return torch.stack([self.x0, self.t.float(), self.scale, self.horizon.float()], dim=1)

    def _info(self, success: torch.Tensor, fail: torch.Tensor | None = None,
              wrong_pick: torch.Tensor | None = None) -> dict:
        no = torch.zeros(self.num_envs, dtype=torch.bool)
        return {
            "success": success,
            "fail": no if fail is None else fail,
            "wrong_pick": no if wrong_pick is None else wrong_pick,
            "elapsed_steps": self.t.clone(),
            "plan_receptacle": torch.tensor([0 if s == TEST_ENV_ID else 1 for s in self.scene_tasks]),
            "plan_picked": self.t >= 2,
            "plan_opened": torch.ones(self.num_envs, dtype=torch.bool),
            "plan_holding": self.t == 2,
            "plan_stage": self.t.clone(),
        }

    def reset(self, *, seed=None, options=None):
        options = options or {}
        idx = options.get("env_idx")
        idx = torch.arange(self.num_envs) if idx is None else torch.as_tensor(idx, dtype=torch.long).flatten()
        if seed is not None:
            seeds = list(seed) if np.iterable(seed) else [seed]
            if len(seeds) == 1 and self.num_envs > 1:
                seeds = seeds + list(np.random.RandomState(seeds[0]).randint(2**31, size=self.num_envs - 1))
            self._main_rng = np.random.RandomState(int(seeds[0]))
        else:
            seeds = list(self._main_rng.randint(2**31, size=self.num_envs))
        index = options.get("episode_index")
        if index is not None and len(index) != self.num_envs:
            raise ValueError(f"options['episode_index'] needs {self.num_envs} indices, got {len(index)}")
        for i in idx.tolist():
            if index is not None:
                self.x0[i] = int(index[i]) / 1000
            else:
                self.x0[i] = float(np.random.RandomState(int(seeds[i]) % 2**32).uniform())
            self.t[i] = 0
        return self._obs(), self._info(torch.zeros(self.num_envs, dtype=torch.bool))

    def step(self, action):
        self._step_calls += 1
        if self.crash_at_step is not None and self._step_calls >= self.crash_at_step:
            os._exit(3)
        if self.raise_at_step is not None and self._step_calls >= self.raise_at_step:
            raise RuntimeError(f"injected failure at step call {self._step_calls}")
        a = torch.as_tensor(np.asarray(action), dtype=torch.float32).reshape(self.num_envs, -1)
        self.t += 1
        reward = self.scale * (self.t.float() + a[:, 0])
        success = a[:, 1] > 0.5
        fail = (a[:, 2] > 0.5) & ~success
        truncated = self.t >= self.horizon
        return self._obs(), reward, success | fail, truncated, self._info(success, fail, fail & (a[:, 3] > 0.5))

    def close(self):
        pass


def _make_b(**kwargs):
    kwargs.setdefault("variant", TEST_ENV_B_ID)
    return AuxDistillTestEnv(**kwargs)


_make_b.accepts_world_kwargs = True
_make_b.accepts_scene_tasks = True
_make_b.accepts_episode_index = True


for _id, _entry in ((TEST_ENV_ID, "tasks.testing:AuxDistillTestEnv"), (TEST_ENV_B_ID, "tasks.testing:_make_b")):
    if _id not in gym.registry:
        gym.register(_id, entry_point=_entry, disable_env_checker=True, order_enforce=False)
