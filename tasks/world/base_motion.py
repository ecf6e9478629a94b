"""world.base_motion "navmesh" on physx: the base stops short of the static scene, as the base of
the setup the paper's numbers came from does (habitat-lab moves it through the navmesh's step
filter, so it never presses on furniture or walls; the kinematic twin's base stops the same way).

Before each control step the base's displacement is predicted with the twin's fitted model of
physx's base controller (tasks/kinematic/motion.py: the forward command, the velocity it already
has, the acceleration cap). Where that step would take the footprint circle (BASE_RADIUS, the
twin's) deeper into a piece's footprint or past a wall, the step does not happen: the forward
command is zeroed and so is the base's velocity, so the base holds still this step (it may still
turn). A base already inside the margin (pushed there by contacts of the arm or the door) may move
in any way that takes it out. The door and the object are not part of the static scene: the base
still meets them physically, as in that setup (its navmesh holds only the static scene)."""
from __future__ import annotations

import torch

from tasks.kinematic import geometry
from tasks.kinematic.geometry import BASE_RADIUS
from tasks.kinematic.motion import base_step


def blocked_base_steps(base_qpos: torch.Tensor, base_vel: torch.Tensor, forward: torch.Tensor,
                       scene: "geometry.SceneTensors", radius: float = BASE_RADIUS) -> torch.Tensor:
    """[B] bool: the control step with forward command `forward` [B] (in [-1, 1]) would take the
    base at base_qpos [B, 3] (x, y, yaw), moving at base_vel [B, 2] (world frame), deeper into the
    static scene than it is now."""
    disp, _, _ = base_step(base_vel, forward, base_qpos[:, 2], torch.zeros_like(forward))
    now = geometry.base_overlap(base_qpos[:, 0:2], radius, scene)
    after = geometry.base_overlap(base_qpos[:, 0:2] + disp, radius, scene)
    return after > now
