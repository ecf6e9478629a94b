"""Tasks as data: a TaskSpec says how a sub-scene's episode starts, how it is rewarded, when it succeeds
or fails, its horizon and its plan stages. FetchHomeEnv (tasks/world.py) evaluates any mix of specs,
one per sub-scene, with batched tensor ops (`torch.where` over the sub-scenes of each spec).

Reward terms are reusable functions of the env (all batched [B]):
  distance deltas  `delta(env, name)` = previous - current distance (positive when closing in), for
                   name in DISTANCES: "ee_obj", "obj_goal", "ee_rest", "ee_handle";
  indicators       `pick_event` (first grasp of the object), `place_event` (first release within
                   0.15 m of the goal), `grasp_handle` (holding the receptacle's handle),
                   `is_open` (receptacle joint past its threshold), `holding`.
A spec lists the distances it needs in `distances`; the env tracks them (prev/delta) each step.

Adding a task (e.g. the aux tasks of issue 4) = subclass TaskSpec, override what differs
(`filter_episodes`, `initialize`, `reward`, `success`, `stage`), and add it to TASK_SPECS.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from tasks import episodes as E

PLACE_DIST = 0.15
REST_DIST = 0.15


# ---------------------------------------------------------------------------------------------
# distances and indicators

def _dist(a, b):
    return torch.linalg.norm(a - b, dim=1)


DISTANCES = {
    "ee_obj": lambda env: _dist(env.ee_pos, env.obj_pos),
    "obj_goal": lambda env: _dist(env.obj_pos, env.goal_pos),
    "ee_rest": lambda env: _dist(env.ee_pos, env.ee_rest_world()),
    "ee_handle": lambda env: _dist(env.ee_pos, env.receptacle_handle_pos()),
}


def delta(env, name: str) -> torch.Tensor:
    return env.dist_delta[name]


def pick_event(env) -> torch.Tensor:
    return env.first_pick


def place_event(env) -> torch.Tensor:
    return env.first_place


def holding(env) -> torch.Tensor:
    return env.holding_obj


def grasp_handle(env) -> torch.Tensor:
    return torch.where(env.receptacle == 1, env.holding_fridge, env.holding_drawer)


def is_open(env) -> torch.Tensor:
    return env.receptacle_open()


def object_at_goal(env) -> torch.Tensor:
    return (_dist(env.obj_pos, env.goal_pos) < PLACE_DIST) & ~env.holding_obj & \
        (torch.linalg.norm(env.obj_vel, dim=1) < 0.2)


def ee_at_rest(env) -> torch.Tensor:
    return _dist(env.ee_pos, env.ee_rest_world()) < REST_DIST


# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TaskSpec:
    name: str = "base"
    horizon: int = 1500
    stage_names: tuple = ("task",)
    stage_caps: tuple = (1500,)
    distances: tuple = ()
    slack: float = 0.0  # per-step reward added every step

    # --- episodes -------------------------------------------------------------------------
    def filter_episodes(self, episodes, difficulty, receptacles):
        return E.filter_episodes(episodes, difficulty, receptacles)

    def initialize(self, env, env_idx, eps) -> None:
        """Task-specific start state after the common reset (robot, object, receptacles)."""

    # --- distance bookkeeping ---------------------------------------------------------------
    def reset_distances(self, env, env_idx):
        for n in self.distances:
            cur = DISTANCES[n](env)
            if n not in env.dist_prev:
                env.dist_prev[n] = cur.clone()
                env.dist_delta[n] = torch.zeros_like(cur)
            env.dist_prev[n][env_idx] = cur[env_idx]
            env.dist_delta[n][env_idx] = 0.0

    def update_distances(self, env):
        for n in self.distances:
            cur = DISTANCES[n](env)
            env.dist_delta[n] = env.dist_prev[n] - cur
            env.dist_prev[n] = cur

    # --- evaluation -------------------------------------------------------------------------
    def stage(self, env) -> torch.Tensor:
        return torch.zeros(env.num_envs, dtype=torch.long, device=env.device)

    def success(self, env) -> torch.Tensor:
        return torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)

    def fail(self, env) -> torch.Tensor:
        caps = torch.tensor(self.stage_caps, device=env.device)
        return env.stage_steps >= caps[env.stage.clamp(0, len(self.stage_caps) - 1)]

    def reward(self, env, info) -> torch.Tensor:
        return torch.zeros(env.num_envs, device=env.device)


@dataclass(frozen=True)
class RearrangeSpec(TaskSpec):
    """Main task: move the object from its start to the goal (within 0.15 m, released, at rest).

    Stages: 0 open (object in a closed fridge / drawer, not opened yet), 1 pick, 2 place.
    Reward: 2 * d(ee->object) while not holding and not placed, 2 * d(object->goal) while holding,
    + 2 on the first pick, + 5 on the first release within 0.15 m of the goal, + 10 on success,
    + `slack` per step (the reference implementation's +0.005), where d(.) is a distance delta
    (positive when closing in). Per-stage step caps (600 open, 700 pick, 700 place) end an episode
    as a failure, as in Habitat; the horizon is 1,500 steps.
    """

    name: str = "rearrange"
    horizon: int = 1500
    stage_names: tuple = ("open", "pick", "place")
    stage_caps: tuple = (600, 700, 700)
    distances: tuple = ("ee_obj", "obj_goal")
    slack: float = 0.005

    def stage(self, env):
        return torch.where(~env.opened & ~env.picked, 0, torch.where(~env.picked, 1, 2)).long()

    def success(self, env):
        return object_at_goal(env)

    def reward(self, env, info):
        hold = holding(env)
        r = 2.0 * delta(env, "ee_obj") * (~hold & ~env.placed) + 2.0 * delta(env, "obj_goal") * hold
        r = r + 2.0 * pick_event(env) + 5.0 * place_event(env) + 10.0 * info["success"] + self.slack
        return r


# ---------------------------------------------------------------------------------------------
# auxiliary tasks (paper appendix "Auxiliary Task Definitions"); single stage, cap = horizon.
# Where the paper writes an indicator (I_pick, I_place, I_open, I_grasp) we pay it once, on the
# step the event first happens (the reference implementation does the same for pick/place).

def respawn(env, env_idx, rng_key, far_from=None, min_dist=None, near=None, max_dist=None, tries=64):
    """Resample the robot spawn of `env_idx` on the navigable floor (numpy per-sub-env, reset
    time only): at least `min_dist` from `far_from` [b, 2] or within `max_dist` of `near` [b, 2].
    When no sample satisfies the bound (small rooms) the best sample is used."""
    import math

    import numpy as np

    from tasks import episodes as E_
    out = []
    for k, i in enumerate(env_idx.tolist()):
        lay = env.layouts[i]
        rng = env._batched_episode_rng[i]
        x0, x1, y0, y1 = lay.nav_box
        best, best_score = None, -1e9
        for _ in range(tries):
            xy = (float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1)))
            if not E_.robot_pose_free(lay, xy):
                continue
            if far_from is not None:
                d = math.dist(xy, far_from[k])
                score = d - min_dist
            else:
                d = math.dist(xy, near[k])
                score = max_dist - d
            if score > best_score:
                best, best_score = xy, score
            if score >= 0:
                break
        if far_from is not None:
            yaw = float(rng.uniform(-math.pi, math.pi))
        else:  # face the target
            yaw = math.atan2(near[k][1] - best[1], near[k][0] - best[0])
        out.append([best[0], best[1], yaw])
    with torch.device(env.device):
        spawn = torch.tensor(out, dtype=torch.float32)
        qpos = env.agent.robot.get_qpos()[env_idx].clone()
        qpos[:, 0:3] = spawn
        env.agent.robot.set_qpos(qpos)
    env.base_start[env_idx] = spawn


def _open_only(episodes):
    return [e for e in episodes if e["kind"] in E.EASY_KINDS]


@dataclass(frozen=True)
class PickSpec(TaskSpec):
    """Pick: spawn >= 3 m from the object (object on an open receptacle, incl. an open fridge or
    drawer), not held. Success: holding it with the ee back within 0.15 m of rest. Reward:
    10 success + 2 d(ee->obj) while not holding + 2 d(ee->rest) while holding + 2 on the pick."""

    name: str = "pick"
    horizon: int = 700
    stage_names: tuple = ("pick",)
    stage_caps: tuple = (700,)
    distances: tuple = ("ee_obj", "ee_rest")
    slack: float = -0.005
    min_spawn_dist: float = 3.0
    kinds: tuple = E.EASY_KINDS

    def filter_episodes(self, episodes, difficulty, receptacles):
        eps = [e for e in E.filter_episodes(episodes, "all", receptacles) if e["kind"] in self.kinds]
        if not eps:
            raise ValueError(f"task {self.name!r}: no episodes for receptacles={receptacles!r}")
        return eps

    def initialize(self, env, env_idx, eps):
        obj = env.obj_start[env_idx][:, :2].cpu().numpy()
        respawn(env, env_idx, "pick", far_from=obj, min_dist=self.min_spawn_dist)
        env.opened[env_idx] = True

    def success(self, env):
        return env.holding_obj & ee_at_rest(env)

    def reward(self, env, info):
        hold = holding(env)
        return (10.0 * info["success"] + 2.0 * delta(env, "ee_obj") * ~hold + 2.0 * delta(env, "ee_rest") * hold
                + 2.0 * pick_event(env) + self.slack)


@dataclass(frozen=True)
class PickFromFridgeSpec(PickSpec):
    """Pick from Fridge: like Pick, object inside an open fridge, spawn within 2 m of it."""

    name: str = "pick_from_fridge"
    kinds: tuple = ("open_fridge",)
    max_spawn_dist: float = 2.0

    def initialize(self, env, env_idx, eps):
        obj = env.obj_start[env_idx][:, :2].cpu().numpy()
        respawn(env, env_idx, "pick_from_fridge", near=obj, max_dist=self.max_spawn_dist)
        env.opened[env_idx] = True


@dataclass(frozen=True)
class PlaceSpec(TaskSpec):
    """Place: spawn >= 3 m from the goal with the object held (at the ee, arm at rest). Success:
    object within 0.15 m of the goal, released, ee back within 0.15 m of rest. Reward:
    10 success + 2 d(obj->goal) while holding + 2 d(ee->rest) while not holding + 5 on the place."""

    name: str = "place"
    horizon: int = 700
    stage_names: tuple = ("place",)
    stage_caps: tuple = (700,)
    distances: tuple = ("obj_goal", "ee_rest")
    slack: float = -0.005

    def filter_episodes(self, episodes, difficulty, receptacles):
        return E.filter_episodes(episodes, "all", receptacles)

    def initialize(self, env, env_idx, eps):
        from mani_skill.utils.structs import Pose

        goal = env.goal_pos[env_idx][:, :2].cpu().numpy()
        respawn(env, env_idx, "place", far_from=goal, min_dist=3.0)
        if env.gpu_sim_enabled:
            env.scene._gpu_apply_all()
            env.scene.px.gpu_update_articulation_kinematics()
            env.scene._gpu_fetch_all()
        ee_pose = env.agent.tcp.pose
        obj_p = ee_pose.p + torch.tensor([0.0, 0.0, -0.10], device=env.device)
        off = ee_pose.inv() * Pose.create_from_pq(obj_p)
        mask = torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)
        mask[env_idx] = True
        env.hold_offset = Pose.create_from_pq(torch.where(mask[:, None], off.p, env.hold_offset.p),
                                              torch.where(mask[:, None], off.q, env.hold_offset.q))
        env.obj.set_pose(Pose.create_from_pq(obj_p[env_idx]))
        env.holding_obj[env_idx] = True
        env.picked[env_idx] = True
        env.opened[env_idx] = True

    def stage(self, env):
        return torch.zeros(env.num_envs, dtype=torch.long, device=env.device)

    def success(self, env):
        return object_at_goal(env) & ee_at_rest(env)

    def reward(self, env, info):
        hold = holding(env)
        return (10.0 * info["success"] + 2.0 * delta(env, "obj_goal") * hold + 2.0 * delta(env, "ee_rest") * ~hold
                + 5.0 * place_event(env) + self.slack)


@dataclass(frozen=True)
class OpenSpec(TaskSpec):
    """Open Fridge / Open Cabinet: spawn anywhere (>= 3 m from the handle where possible), the
    receptacle closed. Success: joint past its threshold (fridge 1.22 rad, drawer 0.45) and the ee
    back within 0.15 m of rest. Reward: 10 success + d(ee->handle) while not open +
    rest_w * d(ee->rest) while open + 5 on opening + 5 on the first handle grasp."""

    name: str = "open_fridge"
    horizon: int = 600
    stage_names: tuple = ("open",)
    stage_caps: tuple = (600,)
    distances: tuple = ("ee_handle", "ee_rest")
    slack: float = -0.005
    kind: str = "closed_fridge"
    rest_w: float = 1.0

    def filter_episodes(self, episodes, difficulty, receptacles):
        return [e for e in episodes if e["kind"] == self.kind]

    def initialize(self, env, env_idx, eps):
        h = env.receptacle_handle_pos()[env_idx][:, :2].cpu().numpy()
        respawn(env, env_idx, self.name, far_from=h, min_dist=3.0)
        env.handle_grasped[env_idx] = False
        env.was_open[env_idx] = False

    def success(self, env):
        return env.receptacle_open() & ee_at_rest(env) & ~grasp_handle(env)

    def reward(self, env, info):
        op = is_open(env)
        first_open = op & ~env.was_open
        g = grasp_handle(env)
        first_grasp = g & ~env.handle_grasped
        env.was_open = env.was_open | op
        env.handle_grasped = env.handle_grasped | g
        return (10.0 * info["success"] + delta(env, "ee_handle") * ~op + self.rest_w * delta(env, "ee_rest") * op
                + 5.0 * first_open + 5.0 * first_grasp + self.slack)


TASK_SPECS = {s.name: s for s in (
    RearrangeSpec(), PickSpec(), PickFromFridgeSpec(), PlaceSpec(),
    OpenSpec(), OpenSpec(name="open_cabinet", kind="closed_cabinet", rest_w=10.0),
)}
