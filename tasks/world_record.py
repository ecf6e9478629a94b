"""The world-state record: everything a task spec reads, as batched tensors over B sub-scenes.

A world backend fills one record after every control step and at every reset; the task specs
(tasks/task_specs.py, tasks/aux_tasks.py) are functions of it and never see the backend. The
distance names in `delta` are DISTANCES: each backend measures those a spec asks for.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import torch

# The distances a spec may shape its reward with (it lists the ones it needs in `distances`):
# ee->object, object->goal, ee->its rest point, ee->the receptacle's handle, and how far the
# receptacle's joint is from its open threshold (0 once past it).
DISTANCES = ("ee_obj", "obj_goal", "ee_rest", "ee_handle", "joint_open")


@dataclass
class WorldRecord:
    receptacle: torch.Tensor  # long: where the object started (tasks.catalog.RECEPTACLE_IDS)
    # the grasp now
    holding_obj: torch.Tensor  # bool
    holding_fridge: torch.Tensor  # bool: the fridge door's handle
    holding_drawer: torch.Tensor  # bool: the cabinet drawer's handle
    # progress in this episode (sticky)
    picked: torch.Tensor  # bool: the object has been held
    opened: torch.Tensor  # bool: the object's receptacle is or has been open (True for open surfaces)
    placed: torch.Tensor  # bool: the object has been released within reach of its goal
    # events of this step
    first_pick: torch.Tensor  # bool: the episode's first grasp of the object
    first_place: torch.Tensor  # bool: the episode's first release of the object at its goal
    release_event: torch.Tensor  # bool: the object was let go
    first_open: torch.Tensor  # bool: the receptacle is open for the first time in the episode
    first_handle_grasp: torch.Tensor  # bool: its handle is held for the first time in the episode
    first_grasp: torch.Tensor  # bool: the episode's first grasp of anything (object or a handle)
    distractor_grip: torch.Tensor  # bool: a grip at a distractor object, nothing attached
    # measurements now
    receptacle_open: torch.Tensor  # bool: the object's receptacle open now (True for open surfaces)
    dist_obj_goal: torch.Tensor  # float: object -> goal (m)
    dist_ee_rest: torch.Tensor  # float: ee -> its rest point (m)
    obj_speed: torch.Tensor  # float: the object's linear speed (m/s)
    delta: dict = field(default_factory=dict)  # name -> float: previous - current distance this step
    # the plan stage (of the sub-scene's task) and the steps spent in it
    stage: torch.Tensor | None = None  # long
    stage_steps: torch.Tensor | None = None  # long
    open_reward: str = "reference"  # the world's rule for the Open tasks' reward (tasks.catalog.OPEN_REWARDS)
    open_grasp_rule: str = "first_grasp"  # its rule for their wrong grasps (tasks.catalog.OPEN_GRASP_RULES)

    @property
    def holding_any(self) -> torch.Tensor:
        """The gripper holds something: the object or either handle."""
        return self.holding_obj | self.holding_fridge | self.holding_drawer

    @property
    def num_envs(self) -> int:
        return self.receptacle.shape[0]

    @property
    def device(self) -> torch.device:
        return self.receptacle.device
