"""Tasks as data: a TaskSpec says which episodes a task runs and how they start, and, as functions
of the world-state record (tasks/world_record.py), its plan stage, success, failure and reward.
A world backend evaluates any mix of specs, one per sub-scene (`torch.where` over each spec's
sub-scenes). A spec reads the record only; it never changes the world.

Reward terms use the record's distance deltas `w.delta[name]` (previous - current, positive when
closing in; the spec lists the names it needs in `distances`) and its one-step events
(`first_pick`, `first_place`, `first_open`, `first_handle_grasp`).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import torch

from tasks import episodes
from tasks.catalog import TASK_HORIZONS
from tasks.world_record import WorldRecord

PLACE_DIST = 0.15
REST_DIST = 0.15


def object_at_goal(w: WorldRecord) -> torch.Tensor:
    return (w.dist_obj_goal < PLACE_DIST) & ~w.holding_obj & (w.obj_speed < 0.2)


def ee_at_rest(w: WorldRecord) -> torch.Tensor:
    return w.dist_ee_rest < REST_DIST


def _zeros(w: WorldRecord, dtype=torch.bool) -> torch.Tensor:
    return torch.zeros(w.num_envs, dtype=dtype, device=w.device)


@dataclass(frozen=True)
class TaskSpec:
    name: str = "base"
    stage_names: tuple = ("task",)
    stage_caps: tuple = (1500,)
    distances: tuple = ()
    slack: float = 0.0  # per-step reward the world adds to `reward` every step
    # how an episode starts, beyond the episode's own poses (the world sets these up)
    starts_holding: bool = False  # the object starts in the gripper, the arm at rest
    start_receptacle: str | None = None  # the target receptacle is this one, closed
    needs_distractors: bool = False  # only a world with distractor objects can host the task

    @property
    def horizon(self) -> int:
        return TASK_HORIZONS[self.name]

    def filter_episodes(self, eps, difficulty, receptacles, kinds=None):
        return episodes.filter_episodes(eps, difficulty, receptacles, kinds)

    def stage(self, w: WorldRecord) -> torch.Tensor:
        return _zeros(w, torch.long)

    def success(self, w: WorldRecord) -> torch.Tensor:
        return _zeros(w)

    def fail(self, w: WorldRecord) -> torch.Tensor:
        caps = _stage_caps(self.stage_caps, str(w.device))
        return w.stage_steps >= caps[w.stage.clamp(0, len(self.stage_caps) - 1)]

    def reward(self, w: WorldRecord, success: torch.Tensor) -> torch.Tensor:
        return _zeros(w, torch.float32)

    def wrong_grasp(self, w: WorldRecord) -> torch.Tensor:
        """Where the ee grips what the task must not grip (a failure; see the Open tasks)."""
        return _zeros(w)

    def release_blocked(self, dist_obj_goal: torch.Tensor) -> torch.Tensor:
        """Where a grip <= 0 keeps the held object under the world's "habitat" release rule: by
        default (place, rearrange) unless the object is within the success distance of its goal."""
        return dist_obj_goal >= PLACE_DIST


@functools.lru_cache(maxsize=None)
def _stage_caps(caps: tuple, device: str) -> torch.Tensor:
    """The caps as a tensor on device, made once (not a host-to-device copy every step)."""
    return torch.tensor(caps, device=device)


@dataclass(frozen=True)
class RearrangeSpec(TaskSpec):
    """Main task: move the object from its start to the goal (within 0.15 m, released, at rest).

    Stages: 0 open (object in a closed fridge / drawer, not opened yet), 1 pick, 2 place, each
    capped (600, 700, 700 steps; running out is a failure, as in Habitat). Reward, Habitat's
    move-objects reward as the paper's experiments configured it: dist_weight * d(ee, object) while
    neither holding nor placed, dist_weight * d(object, goal) while holding, + pick_bonus on the
    first pick, + place_bonus on the first place, + 10 on success, + `slack` every step.
    """

    name: str = "rearrange"
    stage_names: tuple = ("open", "pick", "place")
    stage_caps: tuple = (600, 700, 700)
    distances: tuple = ("ee_obj", "obj_goal")
    slack: float = 0.005
    dist_weight: float = 1.0
    pick_bonus: float = 1.0
    place_bonus: float = 1.0

    def stage(self, w):
        return torch.where(~w.opened & ~w.picked, 0, torch.where(~w.picked, 1, 2)).long()

    def success(self, w):
        return object_at_goal(w)

    def reward(self, w, success):
        hold = w.holding_obj
        r = self.dist_weight * (w.delta["ee_obj"] * (~hold & ~w.placed) + w.delta["obj_goal"] * hold)
        return r + self.pick_bonus * w.first_pick + self.place_bonus * w.first_place + 10.0 * success
