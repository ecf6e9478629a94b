"""Tasks as data: a TaskSpec says how a sub-scene's episode starts, how it is rewarded, when it succeeds
or fails, its horizon and its plan stages. FetchHomeEnv (tasks/world/) evaluates any mix of specs,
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

import functools
from dataclasses import dataclass

import torch

from tasks import episodes as E

PLACE_DIST = 0.15
REST_DIST = 0.15
# The Open tasks' reward: "reference" adds, as the setup the paper's numbers came from, 10 x the
# per-step decrease of |joint - open threshold| until the receptacle has been opened and ends an
# episode on a wrong grasp (penalty 5); "paper" is the appendix's formula alone.
OPEN_REWARDS = ("reference", "paper")


# ---------------------------------------------------------------------------------------------
# distances and indicators

def _dist(a, b):
    return torch.linalg.norm(a - b, dim=1)


DISTANCES = {
    "ee_obj": lambda env: _dist(env.ee_pos, env.obj_pos),
    "obj_goal": lambda env: _dist(env.obj_pos, env.goal_pos),
    "ee_rest": lambda env: _dist(env.ee_pos, env.ee_rest_world()),
    "ee_handle": lambda env: _dist(env.ee_pos, env.receptacle_handle_pos()),
    "joint_open": lambda env: env.receptacle_joint_to_open(),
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
    slack: float = 0.0  # per-step reward the world adds to `reward` every step

    # --- episodes -------------------------------------------------------------------------
    def filter_episodes(self, episodes, difficulty, receptacles, kinds=None):
        return E.filter_episodes(episodes, difficulty, receptacles, kinds)

    def initialize(self, env, env_idx, eps) -> None:
        """Task-specific start state after the common reset (robot, object, receptacles)."""

    # --- per-task bookkeeping (the env tracks the distances in `distances` itself) ------------
    def reset_flags(self, env, env_idx):
        """Per-task state of the sub-envs env_idx at reset, after the distances are reset."""

    def update_flags(self, env):
        """Per-step bookkeeping of this task after the world updated the distance deltas."""

    # --- evaluation -------------------------------------------------------------------------
    def stage(self, env) -> torch.Tensor:
        return torch.zeros(env.num_envs, dtype=torch.long, device=env.device)

    def success(self, env) -> torch.Tensor:
        return torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)

    def fail(self, env) -> torch.Tensor:
        caps = _stage_caps(self.stage_caps, str(env.device))
        return env.stage_steps >= caps[env.stage.clamp(0, len(self.stage_caps) - 1)]

    def reward(self, env, info) -> torch.Tensor:
        return torch.zeros(env.num_envs, device=env.device)

    def wrong_grasp(self, env) -> torch.Tensor:
        """Where the ee grips what the task must not grip (a failure; see the Open tasks)."""
        return torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)

    def release_blocked(self, env) -> torch.Tensor:
        """Where a grip <= 0 keeps the held object under the world's "habitat" release rule: by
        default (place, rearrange) unless the object is within the success distance of its goal."""
        return _dist(env.obj_pos, env.goal_pos) >= PLACE_DIST


@functools.lru_cache(maxsize=None)
def _stage_caps(caps: tuple, device: str) -> torch.Tensor:
    """The caps as a tensor on device, made once (not a host-to-device copy every step)."""
    return torch.tensor(caps, device=device)


@dataclass(frozen=True)
class RearrangeSpec(TaskSpec):
    """Main task: move the object from its start to the goal (within 0.15 m, released, at rest).

    Stages: 0 open (object in a closed fridge / drawer, not opened yet), 1 pick, 2 place.
    Reward (the paper does not write it out; Habitat's move-objects reward as the paper's
    experiments configured it): dist_weight * d(ee->object) while not holding and not placed,
    dist_weight * d(object->goal) while holding, + pick_bonus on the first pick, + place_bonus on the
    first release within 0.15 m of the goal, + 10 on success, + `slack` per step (+0.005), where
    d(.) is a distance delta (positive when closing in). Before the world's rules matched that
    setup the weights were 2 / 2 / 5. Per-stage step caps (600 open, 700 pick, 700 place) end an episode
    as a failure, as in Habitat; the horizon is 1,500 steps.
    """

    name: str = "rearrange"
    horizon: int = 1500
    stage_names: tuple = ("open", "pick", "place")
    stage_caps: tuple = (600, 700, 700)
    distances: tuple = ("ee_obj", "obj_goal")
    slack: float = 0.005
    dist_weight: float = 1.0
    pick_bonus: float = 1.0
    place_bonus: float = 1.0

    def stage(self, env):
        return torch.where(~env.opened & ~env.picked, 0, torch.where(~env.picked, 1, 2)).long()

    def success(self, env):
        return object_at_goal(env)

    def reward(self, env, info):
        hold = holding(env)
        r = self.dist_weight * (delta(env, "ee_obj") * (~hold & ~env.placed) + delta(env, "obj_goal") * hold)
        return r + self.pick_bonus * pick_event(env) + self.place_bonus * place_event(env) + 10.0 * info["success"]


TASK_SPECS = {s.name: s for s in (RearrangeSpec(),)}  # tasks/aux_tasks.py adds the aux specs
