"""The paper's auxiliary tasks (appendix "Auxiliary Task Definitions") as task specs, and their
episodes, derived from the main task's episodes of the same split with the robot's spawn re-drawn
until the task's distance bound holds. docs/world.md gives each task's episodes, spawn, success and
reward, and where this world differs from the paper.
"""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch

from tasks import episodes, layout
from tasks.task_specs import TaskSpec, ee_at_rest, object_at_goal

AUX_EPISODES_VERSION = 1
MAX_SPAWN_TRIES = 256


# ---------------------------------------------------------------------------------------------
# episodes

@lru_cache(maxsize=256)
def _layout(seed: int) -> layout.Layout:
    return layout.make_layout(seed)


def free_spawn_mask(lay: layout.Layout, xy: np.ndarray, r: float = episodes.ROBOT_RADIUS) -> np.ndarray:
    """Vectorised `episodes.robot_pose_free`: [N] bool for robot centres xy [N, 2]."""
    xy = np.asarray(xy, dtype=np.float64)
    ok = (np.abs(xy[:, 0]) <= lay.width / 2 - r) & (np.abs(xy[:, 1]) <= lay.depth / 2 - r)
    for p in lay.pieces.values():
        ok &= p.footprint_distance_sq(xy[:, 0], xy[:, 1]) >= r * r
    return ok


def sample_spawn(lay: layout.Layout, ref_xy, min_dist: float, max_dist: float, rng: np.random.Generator):
    """[x, y, yaw] on the navigable floor with min_dist <= |xy - ref_xy| < max_dist, or None."""
    x0, x1, y0, y1 = lay.nav_box
    xy = np.stack([rng.uniform(x0, x1, MAX_SPAWN_TRIES), rng.uniform(y0, y1, MAX_SPAWN_TRIES)], 1)
    d = np.linalg.norm(xy - np.asarray(ref_xy, dtype=np.float64)[None, :2], axis=1)
    ok = (d >= min_dist) & (d < max_dist)
    ok &= free_spawn_mask(lay, xy)
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return None
    p = xy[idx[0]]
    return [float(p[0]), float(p[1]), float(rng.uniform(-math.pi, math.pi))]


_DERIVED: dict = {}


def derive_episodes(spec: "AuxSpec", episodes: list) -> list:
    """The episodes of an aux task (see the module docstring), cached per (task, source set)."""
    key = (spec.name, len(episodes), episodes[0]["id"], episodes[-1]["id"], episodes[0]["layout"],
           episodes[-1]["layout"])
    if key in _DERIVED:
        return _DERIVED[key]
    task_seed = zlib.crc32(spec.name.encode())
    out = []
    for ep in episodes:
        e = spec.source_episode(ep)
        if e is None:
            continue
        e["task"] = spec.name
        if spec.spawn_ref is not None:
            rng = np.random.default_rng([AUX_EPISODES_VERSION, task_seed, int(ep["id"])])
            ref = e["obj_pos"] if spec.spawn_ref == "obj" else e["goal_pos"]
            spawn = sample_spawn(_layout(int(ep["layout"])), ref, spec.spawn_min, spec.spawn_max, rng)
            if spawn is None:
                continue
            e["spawn"] = spawn
        out.append(e)
    if not out:
        raise ValueError(f"aux task {spec.name!r}: no feasible episode in the source set")
    _DERIVED[key] = out
    return out


def spawn_distance(ep: dict, ref: str = "obj") -> float:
    """Straight-line xy distance of an episode's robot spawn from its object ('obj') or goal."""
    p = ep["obj_pos"] if ref == "obj" else ep["goal_pos"]
    return float(np.hypot(ep["spawn"][0] - p[0], ep["spawn"][1] - p[1]))


# ---------------------------------------------------------------------------------------------
# specs

@dataclass(frozen=True)
class AuxSpec(TaskSpec):
    """Common part of the aux tasks: derived episodes, no failure (horizon truncation)."""

    name: str = "aux"
    stage_names: tuple = ("task",)
    stage_caps: tuple = (10 ** 9,)
    kinds: tuple | None = None  # source episode kinds (None: all)
    spawn_ref: str | None = None  # "obj" | "goal" | None (keep the source spawn)
    spawn_min: float = 0.0
    spawn_max: float = math.inf
    oracle: str = "tasks.scripted.aux:AuxOracle"  # scripted controller (tasks.scripted.make_oracle)

    def filter_episodes(self, eps, difficulty, receptacles, kinds=None):
        """Derived from every main-task episode: an aux task keeps its own distribution (its
        `kinds`) whatever the main task's difficulty, receptacles and kinds."""
        episodes.check_difficulty(difficulty)
        return derive_episodes(self, eps)

    def source_episode(self, ep: dict):
        """This task's version of a main-task episode (a new dict), or None to skip it."""
        if self.kinds is not None and ep["kind"] not in self.kinds:
            return None
        return dict(ep)

    def fail(self, w):
        return torch.zeros(w.num_envs, dtype=torch.bool, device=w.device)


@dataclass(frozen=True)
class PickSpec(AuxSpec):
    """Pick: navigate to the object on an open surface, pick it, return the arm to rest."""

    name: str = "pick"
    stage_names: tuple = ("pick", "rest")
    distances: tuple = ("ee_obj", "ee_rest")
    kinds: tuple | None = None
    spawn_ref: str | None = "obj"
    spawn_min: float = 3.0
    swap_goal: bool = True  # object starts at the source episode's goal (an open surface)

    def source_episode(self, ep):
        e = super().source_episode(ep)
        if e is None or not self.swap_goal:
            return e
        for a, b in (("obj_receptacle", "goal_receptacle"), ("obj_local", "goal_local"), ("obj_pos", "goal_pos")):
            e[a], e[b] = ep[b], ep[a]
        e["source_kind"], e["kind"], e["difficulty"] = ep["kind"], "plain", "easy"
        return e

    def stage(self, w):
        return w.picked.long()

    def success(self, w):
        return w.holding_obj & ee_at_rest(w)

    def fail(self, w):
        # Dropping the object ends the episode, as in Habitat's pick skill: otherwise the shaping
        # could be farmed (lift toward rest, paid; drop, free; reach down to it again, paid; ...).
        # Under the world's default "habitat" release rule a held object is never dropped.
        return w.release_event

    def release_blocked(self, dist_obj_goal):
        return torch.ones(dist_obj_goal.shape[0], dtype=torch.bool, device=dist_obj_goal.device)  # once held, kept

    def reward(self, w, success):
        hold = w.holding_obj
        r = 2.0 * w.delta["ee_obj"] * ~hold + 2.0 * w.delta["ee_rest"] * hold
        return r + 2.0 * w.first_pick + 10.0 * success


@dataclass(frozen=True)
class PickFromFridgeSpec(PickSpec):
    """Pick from Fridge: Pick with the object on the shelf of an open fridge, spawn < 2 m away."""

    name: str = "pick_from_fridge"
    kinds: tuple | None = ("open_fridge",)
    spawn_min: float = 0.0
    spawn_max: float = 2.0
    swap_goal: bool = False


@dataclass(frozen=True)
class PlaceSpec(AuxSpec):
    """Place: start holding the object (arm at rest), carry it to the goal, release it within 0.15 m,
    return the arm to rest."""

    name: str = "place"
    stage_names: tuple = ("place", "rest")
    distances: tuple = ("obj_goal", "ee_rest")
    kinds: tuple | None = None
    spawn_ref: str | None = "goal"
    spawn_min: float = 3.0
    starts_holding: bool = True

    def stage(self, w):
        return (~w.holding_obj).long()

    def success(self, w):
        return object_at_goal(w) & ee_at_rest(w)

    def reward(self, w, success):
        hold = w.holding_obj
        r = 2.0 * w.delta["obj_goal"] * hold + 2.0 * w.delta["ee_rest"] * ~hold
        return r + 5.0 * w.first_place + 10.0 * success


@dataclass(frozen=True)
class OpenSpec(AuxSpec):
    """Open-Fridge / Open-Cabinet: navigate to the receptacle, grasp its handle, open it past the
    threshold, return the arm to rest."""

    name: str = "open_fridge"
    stage_names: tuple = ("open", "rest")
    distances: tuple = ("ee_handle", "ee_rest", "joint_open")
    start_receptacle: str | None = "fridge"
    rest_weight: float = 1.0
    # the main task's closed-receptacle episodes: the object is behind this task's door, as on the
    # main-task steps where this task is relevant (ee->object-start points at it)
    kinds: tuple | None = ("closed_fridge",)

    def source_episode(self, ep):
        e = super().source_episode(ep)
        if e is not None:
            e["source_kind"] = ep["kind"]
        return e

    def stage(self, w):
        return w.receptacle_open.long()

    def success(self, w):
        done = w.receptacle_open & ee_at_rest(w)
        if w.open_grasp_rule == "first_grasp":  # the reference's: with nothing in the gripper
            done = done & ~w.holding_any
        return done

    def wrong_grasp(self, w):
        """Under open_reward "reference" only. open_grasp_rule "first_grasp": the episode's first
        grasp, where it is not this task's handle; "any_grasp": holding the object or the other
        receptacle's handle."""
        if w.open_reward != "reference":
            return torch.zeros(w.num_envs, dtype=torch.bool, device=w.device)
        own, other = ((w.holding_fridge, w.holding_drawer) if self.start_receptacle == "fridge"
                      else (w.holding_drawer, w.holding_fridge))
        if w.open_grasp_rule == "first_grasp":
            return w.first_grasp & ~own
        return w.holding_obj | other

    def fail(self, w):
        return self.wrong_grasp(w)

    def reward(self, w, success):
        # gated on "opened once" (sticky), not on the current joint: with the current state, moving
        # the ee away from rest while closed is free and back while open pays, so pushing the
        # joint back and forth across the threshold would farm reward
        op = w.opened
        r = w.delta["ee_handle"] * ~op + self.rest_weight * w.delta["ee_rest"] * op
        if w.open_reward == "reference":
            # a potential difference (0 past the threshold): unlike the terms above it needs no gate,
            # since pushing the joint back and forth sums to nothing
            r = r + 10.0 * w.delta["joint_open"] - 5.0 * self.wrong_grasp(w)
        return r + 5.0 * w.first_open + 5.0 * w.first_handle_grasp + 10.0 * success


@dataclass(frozen=True)
class CategoryPickSpec(PickSpec):
    """Category Pick (Table 3): Pick on an open surface, spawn < 2 m from the object, target given
    as a category one-hot (no coordinate sensor), RGB camera, distractors (tasks/category_pick.py)."""

    name: str = "category_pick"
    spawn_min: float = 0.0
    spawn_max: float = 2.0
    coordinate_sensor: bool = False
    needs_distractors: bool = True

    def fail(self, w):
        return super().fail(w) | w.distractor_grip  # a grip at a distractor (tasks/category_pick.py)


@dataclass(frozen=True)
class CoordinatePickSpec(CategoryPickSpec):
    """Coordinate Pick: Category Pick's auxiliary twin, with the ee->object coordinate sensor."""

    name: str = "coordinate_pick"
    coordinate_sensor: bool = True


AUX_SPECS = {s.name: s for s in (
    PickSpec(), PlaceSpec(), OpenSpec(),
    OpenSpec(name="open_cabinet", start_receptacle="cabinet", rest_weight=10.0, kinds=("closed_cabinet",)),
    PickFromFridgeSpec(), CategoryPickSpec(), CoordinatePickSpec())}


def aux_spec(name: str) -> AuxSpec:
    """The aux task spec called `name`; ValueError naming the known ones otherwise."""
    if name not in AUX_SPECS:
        raise ValueError(f"unknown aux task {name!r}: expected one of {sorted(AUX_SPECS)}")
    return AUX_SPECS[name]
