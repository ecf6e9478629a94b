"""world.base_motion "navmesh" on physx: the base stops short of the static scene, as the base of
the setup the paper's numbers came from does (habitat-lab moves it through the navmesh's step
filter, so it never presses on furniture or walls; the kinematic twin's base stops the same way).

Before each control step the base's displacement is predicted with the twin's fitted model of
physx's base controller (tasks/kinematic/motion.py: the forward command, the velocity it already
has, the acceleration cap). Where that step would take the footprint circle (BASE_RADIUS, the
twin's) deeper into a piece's footprint or past a wall, the step does not happen: the forward
command is zeroed and so is the base's velocity, so the base holds still this step (it may still
turn). A base already inside the margin (pushed there by contacts of the arm or the door) may move
in any way that takes it out. The footprints hold the closed fridge door and the closed drawer's
handle (geometry.FRONT_PROTRUSION); once the door or drawer opens, it and the object are met
physically, as by that setup's base (its navmesh holds only the static scene)."""
from __future__ import annotations

import torch

from tasks.kinematic import geometry
from tasks.kinematic.geometry import BASE_RADIUS
from tasks.kinematic.motion import base_step


def blocked_base_steps(base_qpos: torch.Tensor, base_vel: torch.Tensor, forward: torch.Tensor,
                       scene: "geometry.SceneTensors", foot: torch.Tensor | None = None,
                       radius: float = BASE_RADIUS) -> torch.Tensor:
    """[B] bool: the control step with forward command `forward` [B] (in [-1, 1]) would take the
    base at base_qpos [B, 3] (x, y, yaw), moving at base_vel [B, 2] (world frame), deeper into the
    static scene (its footprints `foot`, geometry.base_footprints; default: all closed) than it is now."""
    disp, _, _ = base_step(base_vel, forward, base_qpos[:, 2], torch.zeros_like(forward))
    now = geometry.base_overlap(base_qpos[:, 0:2], radius, scene, foot)
    after = geometry.base_overlap(base_qpos[:, 0:2] + disp, radius, scene, foot)
    return after > now
