"""The twin's motion models, fitted to physx_cpu (measured on FetchRearrange-v0 with the world's
suction_ctrl, 20 Hz control, 60 Hz physics):

Base (PDBaseForwardVelController, damping 1000, force limit 500): the forward speed follows the
command c (x 1 m/s) as a first-order lag with time constant BASE_TAU = 0.122 s, its acceleration
capped at BASE_ACCEL = 4.5 m/s^2, to a steady speed BASE_GAIN = 0.994 c. Measured per-step
displacements at c = 0.25, 0.5, 1, -1 (from rest, for 30 steps, then 10 steps at 0): steady 0.01243,
0.02485, 0.0497, -0.04969 m/step; the model's per-step error is under 0.9 mm (largest in the first
steps at c = 1, where the cap binds). The yaw rate follows its command at once (0.075 rad per step at
yaw action 1, BASE_YAW_SCALE 1.5 rad/s), so it is applied directly.

Arm (the target-accumulating PD joint controller): the joints follow their targets as a first-order
lag, q <- q + ARM_TRACK (target - q) each control step, ARM_TRACK = 0.4 (fitted over a 40-step
sinusoidal action: mean joint error 0.017 rad, against 0.09 rad for joints = targets; physx's
gravity sag of the shoulder stays, up to 0.1 rad while moving fast).
"""
from __future__ import annotations

import torch

from tasks.world.robot import BASE_YAW_SCALE

CONTROL_DT = 0.05
BASE_TAU = 0.122
BASE_ACCEL = 4.5
BASE_GAIN = 0.994
BASE_SUBSTEPS = 10
ARM_TRACK = 0.4


def base_step(v: torch.Tensor, forward: torch.Tensor, yaw: torch.Tensor, yaw_action: torch.Tensor):
    """One control step of the base: (displacement [B, 2], new velocity [B, 2], new yaw [B]) from the
    base's world-frame velocity v [B, 2], the forward action [B] and the yaw action [B] (in [-1, 1]).
    As physx's controller, the velocity target is set once per control step along the heading at its
    start, and the x and y joints each follow it (with their own acceleration cap)."""
    h = CONTROL_DT / BASE_SUBSTEPS
    goal = BASE_GAIN * forward[:, None] * torch.stack([torch.cos(yaw), torch.sin(yaw)], 1)
    d = torch.zeros_like(v)
    for _ in range(BASE_SUBSTEPS):
        acc = ((goal - v) / BASE_TAU).clamp(-BASE_ACCEL, BASE_ACCEL)
        v2 = v + acc * h
        d = d + 0.5 * (v + v2) * h
        v = v2
    return d, v, yaw + yaw_action * BASE_YAW_SCALE * CONTROL_DT


def arm_step(q: torch.Tensor, target: torch.Tensor, track: float = ARM_TRACK) -> torch.Tensor:
    """The arm joints [B, 7] after one control step toward their targets."""
    return q + track * (target - q)
