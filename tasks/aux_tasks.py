"""The auxiliary tasks of the paper (appendix "Auxiliary Task Definitions", issue 4), as task specs.

Each task is a `TaskSpec` (tasks/specs.py) added to `TASK_SPECS` on import (replacing any entry
of the same name), so FetchHome-v0 can host it in any sub-scene (`task_names=[...]`), plus its
own registered env id. Each spec names its scripted oracle (tasks/aux_oracle.py), which
`auxdistill-oracle env_id=<id>` runs.

  id                      spec name          horizon  episodes (from the rearrange split)         spawn
  FetchPick-v0            pick               700      any; the object starts at the episode's     >= 3 m from the object
                                                      goal (always an open surface: counter,
                                                      table, side table), goal at its start
  FetchPlace-v0           place              700      any; object starts held, arm at rest        >= 3 m from the goal
  FetchOpenFridge-v0      open_fridge        600      closed_fridge: the object in the closed     anywhere (navigable floor)
                                                      fridge, the target receptacle
  FetchOpenCabinet-v0     open_cabinet       600      closed_cabinet: the object in the closed    anywhere (navigable floor)
                                                      drawer, the target receptacle
  FetchPickFromFridge-v0  pick_from_fridge   700      object in the open fridge                   < 2 m from the object
  FetchCategoryPick-v0 / FetchCoordinatePick-v0: tasks/category_pick.py (specs defined here).

Success (all evaluated every step, tensors [B]):
  pick, pick_from_fridge, *_pick: holding the object (suction grasp within 0.15 m) and the ee
      within 0.15 m of its rest position;
  place: object within 0.15 m of the goal, released, at rest (speed < 0.2 m/s), ee within 0.15 m
      of rest;
  open_fridge / open_cabinet: door >= 1.22 rad / drawer >= 0.45 m and the ee within 0.15 m of rest.

Rewards (d(.) = a distance delta, previous - current, positive when closing in):
  pick:  10 succ + 2 d(ee,obj) [not holding] + 2 d(ee,rest) [holding] + 2 pick_event
  place: 10 succ + 2 d(obj,goal) [holding] + 2 d(ee,rest) [not holding] + 5 place_event
  open_fridge:  10 succ + d(ee,handle) [not open] + d(ee,rest) [open] + 5 open_event + 5 grasp_event
  open_cabinet: 10 succ + d(ee,handle) [not open] + 10 d(ee,rest) [open] + 5 open_event + 5 grasp_event
      ([open] = opened at some step of the episode, so the shaping cannot be farmed by toggling)
  open_*, with the world's default open_reward "reference" (the setup the paper's numbers came
      from): + 10 d(|joint - open threshold|) [not open], and a wrong grasp (the object or the
      other receptacle's handle) ends the episode with -5

Episodes: each aux task derives its episodes from the main task's versioned episode cache of the
same split (so the eval split's layouts stay unseen): the source episodes above, adapted as
described (every layout of a split holds every episode kind, so every task covers every layout),
with the robot spawn re-drawn (deterministically, from the task name and episode id) on the navigable
floor, clear of every piece, until the task's distance bound holds; an episode whose layout has no
such spawn is dropped. Aux tasks ignore `difficulty` and `receptacles` (they select main-task
episodes; each aux task has one fixed distribution), so a run can pass the same kwargs to all.

Where ManiSkill / this world forces a difference from the paper:
  * Distances for the spawn bounds are straight-line (xy) distances from the robot base to the
    object (goal), not Habitat's geodesic distances; the rooms here are one open room, so the two
    are close. (">= 3 m" and "< 2 m" are feasible on every episode of both splits here.)
  * The appendix writes the Place spawn as "without the object in hand", which contradicts its own
    "spawned with the object in hand" (section "Auxiliary Task Learning") and Habitat's Place
    skill; we spawn it held (issue 4), at the pose relative to the ee that the main task's pick
    from a table leaves, arm at rest (kinematic suction hold; the grip must stay > 0 to keep it).
  * The appendix's indicator terms I_pick, I_place, I_open, I_grasp are paid once, on the step
    the event first happens (the world's pick_event / place_event convention). Paid every step,
    5 I_open would out-pay the success bonus and reward never returning the arm to rest.
  * No per-step reward (`slack` 0): the appendix writes each aux task's reward out in full, with
    none; the reference implementation subtracts 0.005 per step in its aux tasks. The main task,
    whose reward the paper does not write out, follows the reference, +0.005 per step included
    (tasks/specs.py).
  * Success needs no explicit "stop" action (Habitat's skills end on success; here the episode
    ends on success through the env's termination).
  * Episodes end on success, at the horizon (truncation, so they can be bootstrapped) or, in the
    pick tasks, when the object is dropped before success (a failure, as in Habitat's pick skill;
    the paper's formula alone would pay a drop-and-regrasp loop); the training-time force
    threshold of the world still applies.
  * Habitat draws each skill's episodes from its own dataset over all scenes; here every task
    covers every layout of a split. The Open tasks use the main task's closed-fridge / closed-
    cabinet episodes, so the object is behind the door they open (its position does not enter
    their reward or success, but the ee->object-start sensor points at the receptacle, as on the
    main-task steps where they are relevant).
  * Habitat's marker for the handle is the handle's centre; the world's `ee_handle` distance is
    to the analytic handle point of the receptacle's door / drawer.
"""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch

from tasks import episodes as E
from tasks import layout as L
from tasks import specs as S
from tasks.registration import register_world_env
from tasks.world import FetchHomeEnv

AUX_EPISODES_VERSION = 1
MAX_SPAWN_TRIES = 256


# ---------------------------------------------------------------------------------------------
# episodes

@lru_cache(maxsize=256)
def _layout(seed: int) -> L.Layout:
    return L.make_layout(seed)


def free_spawn_mask(lay: L.Layout, xy: np.ndarray, r: float = E.ROBOT_RADIUS) -> np.ndarray:
    """Vectorised `episodes.robot_pose_free`: [N] bool for robot centres xy [N, 2]."""
    xy = np.asarray(xy, dtype=np.float64)
    ok = (np.abs(xy[:, 0]) <= lay.width / 2 - r) & (np.abs(xy[:, 1]) <= lay.depth / 2 - r)
    for p in lay.pieces.values():
        ok &= p.footprint_distance_sq(xy[:, 0], xy[:, 1]) >= r * r
    return ok


def sample_spawn(lay: L.Layout, ref_xy, min_dist: float, max_dist: float, rng: np.random.Generator):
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
class AuxSpec(S.TaskSpec):
    """Common part of the aux tasks: derived episodes, no failure (horizon truncation), one-shot
    event flags tracked per task (open_event, grasp_event)."""

    name: str = "aux"
    horizon: int = 700
    stage_names: tuple = ("task",)
    stage_caps: tuple = (10 ** 9,)
    kinds: tuple | None = None  # source episode kinds (None: all)
    spawn_ref: str | None = None  # "obj" | "goal" | None (keep the source spawn)
    spawn_min: float = 0.0
    spawn_max: float = math.inf
    oracle: str = "tasks.aux_oracle:AuxOracle"  # scripted oracle (tasks.oracle.make_oracle)

    def filter_episodes(self, episodes, difficulty, receptacles, kinds=None):
        """Derived from every main-task episode: an aux task keeps its own distribution (its
        `kinds`) whatever the main task's difficulty, receptacles and kinds."""
        E.check_difficulty(difficulty)
        return derive_episodes(self, episodes)

    def source_episode(self, ep: dict):
        """This task's version of a main-task episode (a new dict), or None to skip it."""
        if self.kinds is not None and ep["kind"] not in self.kinds:
            return None
        return dict(ep)

    def fail(self, env):
        return torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)

    # one-shot events (first open / first handle grasp), kept per task in env.aux_flags[name]
    def _flags(self, env):
        flags = getattr(env, "aux_flags", None)
        if flags is None:
            flags = env.aux_flags = {}
        if self.name not in flags or flags[self.name]["opened"].shape[0] != env.num_envs:
            z = torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)
            flags[self.name] = dict(opened=z.clone(), grasped=z.clone(), open_event=z.clone(),
                                    grasp_event=z.clone())
        return flags[self.name]

    def reset_flags(self, env, env_idx):
        f = self._flags(env)
        f["opened"][env_idx] = S.is_open(env)[env_idx]
        f["grasped"][env_idx] = S.grasp_handle(env)[env_idx]
        f["open_event"][env_idx] = False
        f["grasp_event"][env_idx] = False

    def update_flags(self, env):
        f = self._flags(env)
        op, gr = S.is_open(env), S.grasp_handle(env)
        f["open_event"] = op & ~f["opened"]
        f["grasp_event"] = gr & ~f["grasped"]
        f["opened"] = f["opened"] | op
        f["grasped"] = f["grasped"] | gr

    def open_event(self, env):
        return self._flags(env)["open_event"]

    def grasp_event(self, env):
        return self._flags(env)["grasp_event"]


@dataclass(frozen=True)
class PickSpec(AuxSpec):
    """Pick: navigate to the object on an open surface, pick it, return the arm to rest."""

    name: str = "pick"
    horizon: int = 700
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

    def stage(self, env):
        return env.picked.long()

    def success(self, env):
        return S.holding(env) & S.ee_at_rest(env)

    def fail(self, env):
        # Dropping the object ends the episode, as in Habitat's pick skill: otherwise the shaping
        # could be farmed (lift toward rest, paid; drop, free; reach down to it again, paid; ...).
        # Under the world's default "habitat" release rule a held object is never dropped.
        return env.release_event

    def release_blocked(self, env):
        return torch.ones(env.num_envs, dtype=torch.bool, device=env.device)  # once held, kept

    def reward(self, env, info):
        hold = S.holding(env)
        r = 2.0 * S.delta(env, "ee_obj") * ~hold + 2.0 * S.delta(env, "ee_rest") * hold
        return r + 2.0 * S.pick_event(env) + 10.0 * info["success"]


@dataclass(frozen=True)
class PickFromFridgeSpec(PickSpec):
    """Pick from Fridge: Pick with the object on the shelf of an open fridge, spawn < 2 m away."""

    name: str = "pick_from_fridge"
    kinds: tuple | None = ("open_fridge",)
    spawn_min: float = 0.0
    spawn_max: float = 2.0
    swap_goal: bool = False


# ee orientation at the arm's rest pose in the base frame (w, x, y, z), measured on physx_cpu
EE_REST_QUAT_BASE = (-0.52318, -0.45981, 0.50311, -0.51161)
# the held object's pose in the ee frame: the one a Rearrange-oracle pick from a table front leaves
# (measured), so Place starts in the state the main task reaches after picking
HELD_OFFSET_EE = ((0.0165, -0.0884, 0.1052), (0.0184, 0.6943, 0.5538, 0.4593))


def _quat_mul(a, b):
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                        aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


@dataclass(frozen=True)
class PlaceSpec(AuxSpec):
    """Place: start holding the object (arm at rest), carry it to the goal, release it within 0.15 m,
    return the arm to rest."""

    name: str = "place"
    horizon: int = 700
    stage_names: tuple = ("place", "rest")
    distances: tuple = ("obj_goal", "ee_rest")
    kinds: tuple | None = None
    spawn_ref: str | None = "goal"
    spawn_min: float = 3.0

    def initialize(self, env, env_idx, eps):
        """Put the object in the gripper: pose from the analytic ee rest pose (valid on GPU too,
        where link poses are stale until the next physics step)."""
        from mani_skill.utils.structs import Pose

        dev = env.device
        b = len(eps)
        spawn = torch.tensor([e["spawn"] for e in eps], dtype=torch.float32, device=dev)
        yaw = spawn[:, 2]
        c, s = torch.cos(yaw), torch.sin(yaw)
        r = env.ee_rest_base
        ee_p = torch.stack([spawn[:, 0] + c * r[0] - s * r[1], spawn[:, 1] + s * r[0] + c * r[1],
                            torch.full_like(yaw, float(r[2]))], 1)
        qyaw = torch.stack([torch.cos(yaw / 2), torch.zeros_like(yaw), torch.zeros_like(yaw), torch.sin(yaw / 2)], 1)
        ee_q = _quat_mul(qyaw, torch.tensor(EE_REST_QUAT_BASE, device=dev).expand(b, 4))
        ee_pose = Pose.create_from_pq(ee_p, ee_q)
        off = Pose.create_from_pq(torch.tensor([HELD_OFFSET_EE[0]], device=dev).expand(b, 3),
                                  torch.tensor([HELD_OFFSET_EE[1]], device=dev).expand(b, 4))
        obj_pose = ee_pose * off
        obj_p = obj_pose.p
        mask = torch.zeros(env.num_envs, dtype=torch.bool, device=dev)
        mask[env_idx] = True

        def setter(m):
            env.obj.set_pose(obj_pose)
            env.obj.set_linear_velocity(torch.zeros(b, 3, device=dev))
            env.obj.set_angular_velocity(torch.zeros(b, 3, device=dev))
        env._set_masked(mask, setter)
        hp, hq = env.hold_offset.p.clone(), env.hold_offset.q.clone()
        hp[env_idx], hq[env_idx] = off.p, off.q
        env.hold_offset = Pose.create_from_pq(hp, hq)
        env.holding_obj[env_idx] = True
        env.picked[env_idx] = True
        env.obj_start[env_idx] = obj_p
        env._invalidate()

    def stage(self, env):
        return (~S.holding(env)).long()

    def success(self, env):
        return S.object_at_goal(env) & S.ee_at_rest(env)

    def reward(self, env, info):
        hold = S.holding(env)
        r = 2.0 * S.delta(env, "obj_goal") * hold + 2.0 * S.delta(env, "ee_rest") * ~hold
        return r + 5.0 * S.place_event(env) + 10.0 * info["success"]


@dataclass(frozen=True)
class OpenSpec(AuxSpec):
    """Open-Fridge / Open-Cabinet: navigate to the receptacle, grasp its handle, open it past the
    threshold, return the arm to rest."""

    name: str = "open_fridge"
    horizon: int = 600
    stage_names: tuple = ("open", "rest")
    distances: tuple = ("ee_handle", "ee_rest", "joint_open")
    receptacle: str = "fridge"
    rest_weight: float = 1.0
    # the main task's closed-receptacle episodes: the object is behind this task's door, as on the
    # main-task steps where this task is relevant (ee->object-start points at it)
    kinds: tuple | None = ("closed_fridge",)

    def source_episode(self, ep):
        e = super().source_episode(ep)
        if e is not None:
            e["source_kind"] = ep["kind"]
        return e

    def initialize(self, env, env_idx, eps):
        """The target receptacle is this task's (the object's), closed."""
        env.receptacle[env_idx] = 1 if self.receptacle == "fridge" else 2
        env.opened[env_idx] = False

    def stage(self, env):
        return S.is_open(env).long()

    def success(self, env):
        return S.is_open(env) & S.ee_at_rest(env)

    def wrong_grasp(self, env):
        """Holding the object or the other receptacle's handle (open_reward "reference" only)."""
        if env.open_reward != "reference":
            return torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)
        other = env.holding_drawer if self.receptacle == "fridge" else env.holding_fridge
        return env.holding_obj | other

    def fail(self, env):
        return self.wrong_grasp(env)

    def reward(self, env, info):
        # gated on "opened once" (sticky), not on the current joint: with the current state, moving
        # the ee away from rest while closed is free and back while open pays, so pushing the
        # joint back and forth across the threshold would farm reward
        op = env.opened
        r = S.delta(env, "ee_handle") * ~op + self.rest_weight * S.delta(env, "ee_rest") * op
        if env.open_reward == "reference":
            # a potential difference (0 past the threshold): unlike the terms above it needs no gate,
            # since pushing the joint back and forth sums to nothing
            r = r + 10.0 * S.delta(env, "joint_open") - 5.0 * self.wrong_grasp(env)
        return r + 5.0 * self.open_event(env) + 5.0 * self.grasp_event(env) + 10.0 * info["success"]


@dataclass(frozen=True)
class CategoryPickSpec(PickSpec):
    """Category Pick (Table 3): Pick on an open surface, spawn < 2 m from the object, target given
    as a category one-hot (no coordinate sensor), RGB camera, distractors (tasks/category_pick.py)."""

    name: str = "category_pick"
    spawn_min: float = 0.0
    spawn_max: float = 2.0
    coordinate_sensor: bool = False

    def fail(self, env):
        return super().fail(env) | env.wrong_pick  # a grip at a distractor (tasks/category_pick.py)

    def initialize(self, env, env_idx, eps):
        if not hasattr(env, "distractors"):
            raise ValueError(f"task {self.name!r} needs the Category Pick env (distractors, target one-hot): "
                             "use FetchCategoryPick-v0 / FetchCoordinatePick-v0 (tasks/category_pick.py), "
                             "with task_names=[...] for a mix of the two")


@dataclass(frozen=True)
class CoordinatePickSpec(CategoryPickSpec):
    """Coordinate Pick: Category Pick's auxiliary twin, with the ee->object coordinate sensor."""

    name: str = "coordinate_pick"
    coordinate_sensor: bool = True


AUX_SPECS = {s.name: s for s in (
    PickSpec(), PlaceSpec(), OpenSpec(),
    OpenSpec(name="open_cabinet", receptacle="cabinet", rest_weight=10.0, kinds=("closed_cabinet",)),
    PickFromFridgeSpec(), CategoryPickSpec(), CoordinatePickSpec())}
S.TASK_SPECS.update(AUX_SPECS)


def aux_spec(name: str) -> AuxSpec:
    """The aux task spec called `name`; ValueError naming the known ones otherwise."""
    if name not in AUX_SPECS:
        raise ValueError(f"unknown aux task {name!r}: expected one of {sorted(AUX_SPECS)}")
    return AUX_SPECS[name]


# ---------------------------------------------------------------------------------------------
# env ids

class _SingleTaskEnv(FetchHomeEnv):
    def __init__(self, *args, **kwargs):
        names = kwargs.get("task_names")
        if names is not None and any(n != self.default_task for n in names):
            raise ValueError(f"{type(self).__name__} runs only the {self.default_task!r} task; "
                             "use FetchHome-v0 for a task mix")
        super().__init__(*args, **kwargs)


@register_world_env("FetchPick-v0")
class FetchPickEnv(_SingleTaskEnv):
    """Aux task Pick (see tasks/aux_tasks.py)."""

    default_task = "pick"


@register_world_env("FetchPlace-v0")
class FetchPlaceEnv(_SingleTaskEnv):
    """Aux task Place (see tasks/aux_tasks.py)."""

    default_task = "place"


@register_world_env("FetchOpenFridge-v0")
class FetchOpenFridgeEnv(_SingleTaskEnv):
    """Aux task Open-Fridge (see tasks/aux_tasks.py)."""

    default_task = "open_fridge"


@register_world_env("FetchOpenCabinet-v0")
class FetchOpenCabinetEnv(_SingleTaskEnv):
    """Aux task Open-Cabinet (see tasks/aux_tasks.py)."""

    default_task = "open_cabinet"


@register_world_env("FetchPickFromFridge-v0")
class FetchPickFromFridgeEnv(_SingleTaskEnv):
    """Aux task Pick from Fridge (see tasks/aux_tasks.py)."""

    default_task = "pick_from_fridge"
