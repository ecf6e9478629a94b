"""A small batched torch env that follows tasks/api.py exactly, for fast tests and smoke runs.

It stands in for each catalog env id with a toy twin of the same plan structure: a point
"end-effector" moves in a unit box; rearrange-like tasks open a receptacle (reach its handle and
grip), pick the object (reach it and grip) and place it (carry it to the goal). Each task has its
own reward scale and horizon; success terminates, the horizon truncates; finished slots reset
inside step() and info["final_obs"] holds their last observation. reset(options={"episode_index":
[i per slot]}) starts episode i of a fixed list, drawn from a generator seeded by (split, i) only,
as the world's ordered episode lists. Optional fake depth / RGB images
are rendered from the end-effector-to-target offset. state_dict()/load_state_dict() snapshot the
whole env (including its RNG) so a resumed run continues bit-identically.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import torch

from tasks.api import ACTION_DIM, RECEPTACLE_IDS, STATE_DIM, depth_m_to_mm, depth_mm_to_m, episode_index_option

NUM_CATEGORIES = 4
REACH = 0.2  # m: distance at which a stage's target counts as reached
STEP = 0.1  # m: end-effector motion per unit action


@dataclass(frozen=True)
class ToyKind:
    stages: tuple  # subset/order of ("open", "pick", "place")
    receptacle: str | None  # fixed receptacle, or None: sampled from the allowed receptacles
    reward_scale: float
    horizon: int


# One toy twin per catalog env id (tasks/catalog.py).
TOY_KINDS = {
    "FetchRearrange-v0": ToyKind(("open", "pick", "place"), None, 1.0, 60),
    "FetchCategoryPick-v0": ToyKind(("pick",), "open", 1.5, 30),
    "FetchPick-v0": ToyKind(("pick",), "open", 2.0, 30),
    "FetchCoordinatePick-v0": ToyKind(("pick",), "open", 2.0, 30),
    "FetchPlace-v0": ToyKind(("place",), "open", 0.5, 30),
    "FetchOpenFridge-v0": ToyKind(("open",), "fridge", 3.0, 30),
    "FetchOpenCabinet-v0": ToyKind(("open",), "cabinet", 2.5, 30),
    "FetchPickFromFridge-v0": ToyKind(("pick",), "fridge", 1.0, 30),
}


# The world's episode kinds (tasks.episodes.KINDS) as toy receptacles: easy kinds start open.
TOY_KIND_RECEPTACLE = {"plain": 0, "open_cabinet": 0, "open_fridge": 0, "closed_fridge": 1, "closed_cabinet": 2}


class ToyTaskEnv:
    """Batched toy multi-task env. task_index[b] selects env_ids[task_index[b]] for slot b."""

    def __init__(
        self,
        env_ids: Sequence[str],
        task_index: Sequence[int],
        onehot_index: Sequence[int],
        num_tasks_max: int,
        obs_mode: str = "state",
        camera_size: int = 16,
        receptacles: Sequence[str] = ("open", "fridge", "cabinet"),
        kinds: Sequence[str] | None = None,
        difficulty: str = "all",
        split: str = "train",
        seed: int = 0,
        device: str | torch.device = "cpu",
        horizon_scale: float = 1.0,
    ):
        unknown = [e for e in env_ids if e not in TOY_KINDS]
        if unknown:
            raise ValueError(f"toy env has no twin for {unknown}; known: {sorted(TOY_KINDS)}")
        if len(task_index) != len(onehot_index):
            raise ValueError("task_index and onehot_index must have one entry per slot")
        self.device = torch.device(device)
        self.env_ids = list(env_ids)
        self.num_envs = len(task_index)
        self.num_tasks_max = num_tasks_max
        self.task_index = torch.as_tensor(list(task_index), dtype=torch.long, device=self.device)
        self.onehot_index = torch.as_tensor(list(onehot_index), dtype=torch.long, device=self.device)
        self.obs_mode = obs_mode
        self.camera_size = camera_size
        if split not in ("train", "eval"):
            raise ValueError(f"split={split!r} is not one of train, eval")
        self._list_seed = 0 if split == "train" else 1_000_000  # the two splits' episode lists differ
        rec = [RECEPTACLE_IDS[r] for r in receptacles]
        if difficulty == "easy":
            rec = [r for r in rec if r == 0]
        elif difficulty == "hard":
            rec = [r for r in rec if r != 0]
        if kinds is not None:  # the toy's receptacle 0 stands for every easy kind (it starts open)
            bad = sorted(set(kinds) - set(TOY_KIND_RECEPTACLE))
            if bad:
                raise ValueError(f"unknown episode kinds {bad}: expected some of {sorted(TOY_KIND_RECEPTACLE)}")
            rec = [r for r in rec if r in {TOY_KIND_RECEPTACLE[k] for k in kinds}]
        if not rec:
            raise ValueError(f"no receptacle left for difficulty={difficulty} in {list(receptacles)}, kinds {kinds}")
        self._allowed_rec = torch.tensor(rec, dtype=torch.long)
        kinds = [TOY_KINDS[self.env_ids[int(i)]] for i in task_index]
        d = self.device
        self._has_open = torch.tensor(["open" in k.stages for k in kinds], device=d)
        self._has_pick = torch.tensor(["pick" in k.stages for k in kinds], device=d)
        self._has_place = torch.tensor(["place" in k.stages for k in kinds], device=d)
        self._fixed_rec = torch.tensor(
            [-1 if k.receptacle is None else RECEPTACLE_IDS[k.receptacle] for k in kinds], device=d)
        self._scale = torch.tensor([k.reward_scale for k in kinds], device=d)
        self._horizon = torch.tensor(
            [max(2, int(round(k.horizon * horizon_scale))) for k in kinds], device=d)
        self._category = any(self.env_ids[int(i)] == "FetchCategoryPick-v0" for i in task_index)
        self.obs_shapes = {"state": (STATE_DIM,), "task_onehot": (num_tasks_max,)}
        if obs_mode in ("depth", "rgbd"):
            self.obs_shapes["depth"] = (1, camera_size, camera_size)
        if obs_mode in ("rgb", "rgbd"):
            self.obs_shapes["rgb"] = (3, camera_size, camera_size)
        if self._category:
            self.obs_shapes["target_onehot"] = (NUM_CATEGORIES,)
        self._gen = torch.Generator().manual_seed(seed)
        B = self.num_envs
        z3 = torch.zeros(B, 3, device=d)
        self._s = {
            "ee": z3.clone(), "obj": z3.clone(), "goal": z3.clone(), "handle": z3.clone(),
            "joints": torch.zeros(B, 7, device=d), "base": z3.clone(),
            "holding": torch.zeros(B, dtype=torch.bool, device=d),
            "picked": torch.zeros(B, dtype=torch.bool, device=d),
            "opened": torch.zeros(B, dtype=torch.bool, device=d),
            "placed": torch.zeros(B, dtype=torch.bool, device=d),
            "receptacle": torch.zeros(B, dtype=torch.long, device=d),
            "category": torch.zeros(B, dtype=torch.long, device=d),
            "t": torch.zeros(B, dtype=torch.long, device=d),
            "ret": torch.zeros(B, device=d),
            "prev_dist": torch.zeros(B, device=d),
        }

    # ---- snapshots -------------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {"state": {k: v.clone() for k, v in self._s.items()}, "rng": self._gen.get_state()}

    def load_state_dict(self, sd: dict) -> None:
        for k, v in sd["state"].items():
            self._s[k].copy_(v.to(self.device))
        self._gen.set_state(sd["rng"])

    # ---- episode logic ---------------------------------------------------------------------
    def _rand(self, *shape) -> torch.Tensor:
        return torch.rand(*shape, generator=self._gen).to(self.device)

    def _reset_slots(self, mask: torch.Tensor) -> None:
        n = int(mask.sum())
        if n == 0:
            return
        s = self._s
        idx = mask.nonzero(as_tuple=True)[0]
        s["ee"][idx] = 0.0
        s["obj"][idx] = self._rand(n, 3) * 2 - 1
        s["goal"][idx] = self._rand(n, 3) * 2 - 1
        s["handle"][idx] = self._rand(n, 3) * 2 - 1
        s["joints"][idx] = 0.0
        s["base"][idx] = 0.0
        pick_rec = self._allowed_rec[
            (self._rand(n) * len(self._allowed_rec)).long().clamp(max=len(self._allowed_rec) - 1).cpu()
        ].to(self.device)
        fixed = self._fixed_rec[idx]
        rec = torch.where(fixed >= 0, fixed, pick_rec)
        s["receptacle"][idx] = rec
        s["category"][idx] = (self._rand(n) * NUM_CATEGORIES).long().clamp(max=NUM_CATEGORIES - 1)
        # Tasks without an open stage start with the receptacle open; the place task starts held.
        s["opened"][idx] = (rec == 0) | ~self._has_open[idx]
        # Open-only tasks are defined on a closed receptacle.
        only_open = self._has_open[idx] & ~self._has_pick[idx]
        s["opened"][idx] = s["opened"][idx] & ~only_open
        start_held = self._has_place[idx] & ~self._has_pick[idx]
        s["holding"][idx] = start_held
        s["picked"][idx] = start_held
        s["placed"][idx] = False
        s["t"][idx] = 0
        s["ret"][idx] = 0.0
        s["prev_dist"][idx] = self._target_dist()[idx]

    def _target(self) -> torch.Tensor:
        s = self._s
        need_open = ~s["opened"]
        need_pick = s["opened"] & ~s["holding"] & ~s["placed"]
        tgt = torch.where(need_open[:, None], s["handle"], s["goal"])
        tgt = torch.where(need_pick[:, None], s["obj"], tgt)
        return tgt

    def _target_dist(self) -> torch.Tensor:
        return (self._target() - self._s["ee"]).norm(dim=-1)

    def _obs(self) -> dict:
        s = self._s
        B = self.num_envs
        state = torch.cat(
            [s["obj"] - s["ee"], s["goal"] - s["ee"], s["holding"].float()[:, None],
             s["handle"] - s["ee"], s["joints"], s["base"]], dim=-1)
        onehot = torch.zeros(B, self.num_tasks_max, device=self.device)
        onehot[torch.arange(B, device=self.device), self.onehot_index] = 1.0
        obs = {"state": state, "task_onehot": onehot}
        if "depth" in self.obs_shapes or "rgb" in self.obs_shapes:
            H = self.camera_size
            off = (self._target() - s["ee"]).clamp(-1, 1)
            lin = torch.linspace(-1, 1, H, device=self.device)
            gy, gx = torch.meshgrid(lin, lin, indexing="ij")
            blob = torch.exp(-((gx - off[:, 0, None, None]) ** 2 + (gy - off[:, 1, None, None]) ** 2) / 0.1)
            depth = (2.0 + off[:, 2, None, None] * 0.5) - blob
            if "depth" in self.obs_shapes:
                # whole millimetres, as ManiSkill's int16 cameras give
                obs["depth"] = depth_mm_to_m(depth_m_to_mm(depth[:, None]))
            if "rgb" in self.obs_shapes:
                obs["rgb"] = (blob[:, None].expand(B, 3, H, H) * 255).to(torch.uint8)
        if "target_onehot" in self.obs_shapes:
            obs["target_onehot"] = torch.nn.functional.one_hot(s["category"], NUM_CATEGORIES).float()
        return obs

    def _plan_info(self) -> dict:
        s = self._s
        stage = torch.where(~s["opened"], 0, torch.where(~s["holding"] & ~s["placed"], 1, 2))
        return {
            "plan_receptacle": s["receptacle"].clone(),
            "plan_picked": s["picked"].clone(),
            "plan_opened": s["opened"].clone(),
            "plan_holding": s["holding"].clone(),
            "plan_stage": stage.long(),
            # the toy has no rest pose and its skills succeed without one: "at rest" always
            "ee_at_rest": torch.ones_like(s["holding"]),
            "receptacle_open": s["opened"].clone(),  # a toy receptacle never closes again
        }

    def _reset_listed(self, index: list) -> None:
        """Slot b starts episode index[b] of the fixed list (the run's generator is kept)."""
        kept = self._gen.get_state()
        for b, i in enumerate(index):
            self._gen.manual_seed(self._list_seed + i)
            mask = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
            mask[b] = True
            self._reset_slots(mask)
        self._gen.set_state(kept)

    def reset(self, seed: int | None = None, options: dict | None = None):
        index = episode_index_option(options, self.num_envs, "the toy env")
        if seed is not None:
            self._gen.manual_seed(seed)
        if index is not None:
            self._reset_listed(index)
        else:
            self._reset_slots(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))
        info = self._plan_info()
        B = self.num_envs
        info.update(
            success=torch.zeros(B, dtype=torch.bool, device=self.device),
            episode_done=torch.zeros(B, dtype=torch.bool, device=self.device),
            episode_return=torch.zeros(B, device=self.device),
            episode_length=torch.zeros(B, dtype=torch.long, device=self.device),
            episode_success=torch.zeros(B, dtype=torch.bool, device=self.device),
            episode_picked=torch.zeros(B, dtype=torch.bool, device=self.device),
            episode_opened=torch.zeros(B, dtype=torch.bool, device=self.device),
            episode_failed=torch.zeros(B, dtype=torch.bool, device=self.device),
            episode_wrong_pick=torch.zeros(B, dtype=torch.bool, device=self.device),
            episode_released=torch.zeros(B, dtype=torch.bool, device=self.device),
            episode_force=torch.zeros(B, dtype=torch.bool, device=self.device),
        )
        return self._obs(), info

    def step(self, action: torch.Tensor):
        s = self._s
        a = action.to(self.device).float().clamp(-1, 1)
        if a.shape != (self.num_envs, ACTION_DIM):
            raise ValueError(f"action shape {tuple(a.shape)} != ({self.num_envs}, {ACTION_DIM})")
        grip = a[:, 9] > 0
        s["ee"] = (s["ee"] + STEP * a[:, :3]).clamp(-1.2, 1.2)
        s["joints"] = (s["joints"] + 0.05 * a[:, 3:10]).clamp(-1, 1)
        s["base"] = 0.1 * a[:, 7:10]
        tgt = self._target()
        near = (tgt - s["ee"]).norm(dim=-1) < REACH
        stage_done = torch.zeros_like(near)
        open_now = ~s["opened"] & near & grip
        s["opened"] |= open_now
        stage_done |= open_now
        pick_now = ~open_now & s["opened"] & ~s["holding"] & ~s["placed"] & near & grip & self._has_pick
        s["holding"] |= pick_now
        s["picked"] |= pick_now
        stage_done |= pick_now
        place_now = ~open_now & ~pick_now & s["holding"] & near & self._has_place
        s["holding"] &= ~place_now
        s["placed"] |= place_now
        stage_done |= place_now
        s["obj"] = torch.where(s["holding"][:, None], s["ee"], s["obj"])
        success = torch.where(self._has_place, s["placed"],
                              torch.where(self._has_pick, s["picked"], s["opened"]))
        dist = self._target_dist()
        reward = self._scale * ((s["prev_dist"] - dist) + stage_done.float()) + 5.0 * success.float() - 0.001
        s["prev_dist"] = dist
        s["t"] += 1
        s["ret"] += reward
        terminated = success.clone()
        truncated = (s["t"] >= self._horizon) & ~terminated
        done = terminated | truncated
        final_obs = self._obs()
        info = {
            "success": success.clone(),
            "episode_done": done.clone(),
            "episode_return": s["ret"].clone(),
            "episode_length": s["t"].clone(),
            "episode_success": success & done,
            "episode_picked": s["picked"] & done,
            "episode_opened": s["opened"] & done,
            "episode_failed": torch.zeros_like(done),  # the toy task has no failure condition
            "episode_wrong_pick": torch.zeros_like(done),
            "episode_released": torch.zeros_like(done),
            "episode_force": torch.zeros_like(done),
        }
        self._reset_slots(done)
        obs = self._obs()
        info.update(self._plan_info())
        info["final_obs"] = final_obs
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        pass
