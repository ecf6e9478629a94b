"""Category Pick (paper Table 3) and its auxiliary twin Coordinate Pick: FetchCategoryHomeEnv, the
world with `num_distractors` distractor objects per sub-scene and the observation
`extra["target_onehot"]` [B, 20] (the target's category). In "category_pick" sub-scenes the
ee->object-start entries of the state are zero; "coordinate_pick" keeps them. A grip at a
distractor with the target out of reach ends the episode as a failure (info "wrong_pick").
kwargs besides the world's: `categories` (target category ids to keep), `num_distractors`.
docs/world.md has the details and the differences from the paper.
"""
from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np
import sapien
import torch
from mani_skill.utils.structs import Actor, Pose

from tasks import layout
from tasks.objects import CATEGORIES, NUM_CATEGORIES
from tasks.world import GRASP_DIST, FetchHomeEnv, STATE_DIM
from tasks.world.scene import object_builder

CATEGORY_TASKS = ("category_pick", "coordinate_pick")
NUM_DISTRACTORS = 3
DISTRACTOR_STRIDE = 6
MIN_SEPARATION = 0.3


def check_category(c) -> int:
    """A category id as int; ValueError unless it is an integer in [0, NUM_CATEGORIES)."""
    if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or not 0 <= int(c) < NUM_CATEGORIES:
        raise ValueError(f"category id {c!r} out of range: expected an integer in [0, {NUM_CATEGORIES})")
    return int(c)


def target_onehot(categories, device=None) -> torch.Tensor:
    """float32 [B, NUM_CATEGORIES] one-hot of category ids (checked)."""
    ids = [check_category(c) for c in categories]
    return torch.nn.functional.one_hot(torch.tensor(ids, dtype=torch.long, device=device), NUM_CATEGORIES).float()


def distractor_categories(target: int, n: int) -> list:
    target = check_category(target)
    return [(target + 1 + DISTRACTOR_STRIDE * j) % NUM_CATEGORIES for j in range(n)]


class FetchCategoryHomeEnv(FetchHomeEnv):
    """Category Pick / Coordinate Pick host (see the module docstring)."""

    default_task = "category_pick"
    hosts_distractors = True
    mix_env_id = "FetchCategoryPick-v0"  # hosts category/coordinate pick mixes (tasks/multitask/, GPU)

    def __init__(self, *args, categories: Optional[Sequence[int]] = None, num_distractors: int = NUM_DISTRACTORS,
                 task_names: Optional[Sequence[str]] = None, obs_mode: Optional[str] = None, **kwargs):
        if isinstance(num_distractors, bool) or not isinstance(num_distractors, int) or \
                not 0 <= num_distractors < NUM_CATEGORIES:
            raise ValueError(f"num_distractors must be an int in [0, {NUM_CATEGORIES}), got {num_distractors!r}")
        if categories is not None:
            categories = sorted({check_category(c) for c in categories})
            if not categories:
                raise ValueError("categories must name at least one category id")
        names = list(task_names) if task_names is not None else [self.default_task]
        bad = sorted({n for n in names if n not in CATEGORY_TASKS})
        if bad:
            raise ValueError(f"{type(self).__name__} hosts only {CATEGORY_TASKS}, got {bad}; "
                             "use FetchHome-v0 for other task mixes")
        self.num_distractors = num_distractors
        self._category_filter = categories
        self._filtered = False
        super().__init__(*args, task_names=names, obs_mode="rgb" if obs_mode is None else obs_mode, **kwargs)

    # ------------------------------------------------------------------------------------------
    def _apply_category_filter(self):
        if self._filtered or self._category_filter is None:
            return
        keep = set(self._category_filter)
        for name, eps in self.episodes.items():
            kept = [e for e in eps if e["category"] in keep]
            if not kept:
                raise ValueError(f"no {name} episodes with target categories {sorted(keep)}")
            self.episodes[name] = kept
        self._index_episodes()
        self._filtered = True

    def _load_scene(self, options: dict):
        self._apply_category_filter()
        super()._load_scene(options)
        self.distractor_cats = [distractor_categories(c, self.num_distractors) for c in self.categories]
        self.distractors = []
        for j in range(self.num_distractors):
            parts = [self._build_distractor(i, CATEGORIES[cats[j]], j) for i, cats in enumerate(self.distractor_cats)]
            self.distractors.append(Actor.merge(parts, f"distractor_{j}"))

    def _build_distractor(self, i, cat, j):
        b = object_builder(self.scene, i, cat, sapien.Pose([0.5 * j, 0, 3.0 + i]))
        return b.build(name=f"distractor_{j}_{i}")

    def _after_reconfigure(self, options):
        super()._after_reconfigure(options)
        self._target_onehot = target_onehot(self.categories, device=self.device)
        self._coord_mask = torch.tensor([self.unique_specs[k].coordinate_sensor for k in self._task_of_env],
                                        dtype=torch.bool, device=self.device)
        self.distractor_pos = torch.zeros(self.num_envs, self.num_distractors, 3, device=self.device)

    # ------------------------------------------------------------------------------------------
    def _distractor_layout(self, i: int, rng) -> list:
        """Positions [[x, y, z]] * num_distractors for sub-scene i (numpy, deterministic from rng)."""
        lay, ep = self.layouts[i], self.current_episodes[i]
        target = np.asarray(self._object_start(i, ep)[:2])
        placed = [target]
        out = []
        for j, c in enumerate(self.distractor_cats[i]):
            cat = CATEGORIES[c]
            plain = layout.PLAIN_RECEPTACLES
            recs = [ep["obj_receptacle"]] if j == 0 and ep["obj_receptacle"] in plain else []
            recs += [plain[int(k)] for k in rng.permutation(len(plain))]
            pos = None
            for rec in recs:
                for _ in range(20):
                    lx, ly = layout.sample_surface_point(lay, rec, rng, cat.half_extent)
                    xy = lay.pieces[rec].to_world(np.array([lx, ly]))
                    if all(np.linalg.norm(xy - p) >= MIN_SEPARATION for p in placed):
                        pos = [float(xy[0]), float(xy[1]), lay.surface_z(rec) + cat.half_height + 0.002]
                        break
                if pos is not None:
                    break
            if pos is None:  # no room anywhere (never seen): stand it in a room corner, off the nav box
                pos = [-lay.width / 2 + 0.2 + 0.15 * j, -lay.depth / 2 + 0.2, cat.half_height + 0.002]
            placed.append(np.asarray(pos[:2]))
            out.append(pos)
        return out

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        super()._initialize_episode(env_idx, options)
        self.distractor_grip[env_idx] = False
        if not self.num_distractors:
            return
        idx = env_idx.cpu().numpy().tolist()
        pos = torch.tensor([self._distractor_layout(i, self._batched_episode_rng[i]) for i in idx],
                           dtype=torch.float32, device=self.device)  # [b, K, 3]
        yaws = torch.tensor(np.array([self._batched_episode_rng[i].uniform(0.0, 2 * math.pi, len(self.distractors))
                                      for i in idx]), dtype=torch.float32, device=self.device)  # [b, K], own RNG each
        b = len(idx)
        for j, actor in enumerate(self.distractors):
            yaw = yaws[:, j]
            q = torch.stack([torch.cos(yaw / 2), torch.zeros_like(yaw), torch.zeros_like(yaw), torch.sin(yaw / 2)], 1)
            actor.set_pose(Pose.create_from_pq(pos[:, j], q))
            actor.set_linear_velocity(torch.zeros(b, 3, device=self.device))
            actor.set_angular_velocity(torch.zeros(b, 3, device=self.device))
        self.distractor_pos[env_idx] = pos
        self._invalidate()  # (on GPU, ManiSkill's reset applies these poses after this hook)

    # ------------------------------------------------------------------------------------------
    def _step_action(self, action):
        free = ~self.holding_anything()  # before this step's grasp update
        a = super()._step_action(action)
        if action is None or not self.num_distractors:
            self.distractor_grip = torch.zeros_like(free)
        else:
            d = torch.stack([actor.pose.p for actor in self.distractors], 1) - self.ee_pos[:, None]  # [B, K, 3]
            at_distractor = (torch.linalg.norm(d, dim=2) < GRASP_DIST).any(1)
            self.distractor_grip = free & (a[:, 9] > 0) & ~self.holding_anything() & at_distractor
        self.record.distractor_grip = self.distractor_grip
        return a

    def evaluate(self) -> dict:
        info = super().evaluate()
        info["wrong_pick"] = self.distractor_grip.clone()
        return info

    def _get_obs_extra(self, info: dict):
        extra = super()._get_obs_extra(info)
        state = extra["state"].clone()
        state[:, 0:3] = torch.where(self._coord_mask[:, None], state[:, 0:3], torch.zeros_like(state[:, 0:3]))
        extra["state"] = state
        extra["target_onehot"] = self._target_onehot
        return extra

    def contract_obs(self, raw_obs) -> dict:
        """The learner's contract keys, "target_onehot" [B, 20] included."""
        from tasks.observations import to_contract_obs

        if isinstance(raw_obs, (torch.Tensor, np.ndarray)):
            flat = torch.as_tensor(raw_obs).float()
            flat = flat[None] if flat.ndim == 1 else flat
            k = self.num_tasks_max
            if flat.shape[-1] != STATE_DIM + k + NUM_CATEGORIES:
                raise ValueError(f"flat observation has {flat.shape[-1]} entries, expected "
                                 f"{STATE_DIM}+{k}+{NUM_CATEGORIES}")
            return {"state": flat[:, :STATE_DIM], "task_onehot": flat[:, STATE_DIM:STATE_DIM + k],
                    "target_onehot": flat[:, STATE_DIM + k:]}
        extra = dict(raw_obs["extra"])
        tgt = extra.pop("target_onehot")
        out = to_contract_obs(dict(raw_obs, extra=extra))
        out["target_onehot"] = torch.as_tensor(tgt).float()
        return out

