"""The action of FetchHomeEnv (a mixin): the paper's 10-D suction_ctrl action expanded to the
fetch_suction agent's 13-D controller, or an action of one of ManiSkill's Fetch modes; either
drives the suction grasp, then the step's progress is updated."""
from __future__ import annotations

import numpy as np
import torch

from tasks.catalog import ACTION_DIM
from tasks.world.robot import HEAD_TILT, MAX_ARM_STEP, SUCTION_CTRL, TORSO


def expand_suction_action(a: torch.Tensor, arm_step: float) -> torch.Tensor:
    """[B, 10] in [-1, 1] -> the suction_ctrl controller's [B, 13]: arm deltas scaled to arm_step,
    fingers open, head and torso at their start targets, base forward and yaw."""
    full = torch.zeros(a.shape[0], 13, device=a.device)
    full[:, :7] = a[:, :7] * (arm_step / MAX_ARM_STEP)
    full[:, 7] = 1.0  # fingers open
    full[:, 8] = 0.0  # head pan
    full[:, 9] = HEAD_TILT
    full[:, 10] = TORSO
    full[:, 11] = a[:, 7]
    full[:, 12] = a[:, 8]
    return full


class SuctionActions:
    """The action step of FetchHomeEnv (see the module docstring)."""

    def _step_action(self, action):
        if action is None:
            return super()._step_action(None)
        if self.control_mode != SUCTION_CTRL:
            return self._step_fetch_action(action)
        a = self._batched(action)
        if a.shape[-1] != ACTION_DIM:
            raise ValueError(f"action must have {ACTION_DIM} entries (7 arm, base forward, base yaw, grip), "
                             f"got shape {tuple(a.shape)}")
        a = a.clamp(-1.0, 1.0)
        if self.base_motion == "navmesh":
            a = a.clone()
            a[:, 7] = self._stop_base_at_scene(a[:, 7])
        super()._step_action(expand_suction_action(a, self.arm_step))
        self._update_grasp(a[:, 9])
        self._update_progress()
        return a

    def _batched(self, action) -> torch.Tensor:
        """An action (array or tensor, [D] or [B, D]) as a float32 [B, D] tensor on the env's device."""
        a = torch.as_tensor(np.asarray(action) if not isinstance(action, torch.Tensor) else action,
                            dtype=torch.float32, device=self.device)
        return a[None].expand(self.num_envs, -1) if a.ndim == 1 else a

    def _stop_base_at_scene(self, forward: torch.Tensor) -> torch.Tensor:
        """world.base_motion "navmesh" (tasks/world/base_motion.py): the forward command [B], zeroed
        where this step would take the base into the static scene; there the base's velocity is
        zeroed too, so it holds still this step."""
        # these import the twin's geometry, which imports tasks.world: not at import time
        from tasks.kinematic.geometry import base_footprints
        from tasks.world.base_motion import blocked_base_steps
        robot = self.agent.robot
        qpos, qvel = robot.get_qpos(), robot.get_qvel()
        foot = base_footprints(self.base_scene, self.fridge_qpos.float(), self.drawer_qpos.float())
        blocked = blocked_base_steps(qpos[:, 0:3].float(), qvel[:, 0:2].float(), forward.float().clamp(-1.0, 1.0),
                                     self.base_scene, foot)
        if self.gpu_sim_enabled or bool(blocked.any()):
            qvel = qvel.clone()
            qvel[:, 0:2] = torch.where(blocked[:, None], torch.zeros_like(qvel[:, 0:2]), qvel[:, 0:2])
            robot.set_qvel(qvel)
            if self.gpu_sim_enabled:
                self.scene._gpu_apply_all()
        return torch.where(blocked, torch.zeros_like(forward), forward)

    def _step_fetch_action(self, action):
        """An action of one of ManiSkill's Fetch modes: Fetch's own controllers take all of it (arm,
        fingers, head, torso, base, as on stock Fetch); the gripper dimension also drives the suction
        grasp: commanding the fingers closed (< 0; 1 opens them, -1 closes them) grips."""
        width = self.single_action_space.shape[0]
        if not isinstance(action, dict) and np.shape(action)[-1:] != (width,):
            raise ValueError(f"action must have {width} entries in control_mode {self.control_mode!r} "
                             f"({self.agent.controller.action_mapping}), got shape {tuple(np.shape(action))}")
        if self.base_motion == "navmesh":
            if isinstance(action, dict):
                raise ValueError("base_motion='navmesh' stops the base command of an array action; a dict action "
                                 "(a control-mode switch) would bypass it: pass the mode's array action")
            action = self._batched(action).clone()
            fwd, _ = self.agent.controller.action_mapping["base"]  # Fetch's base: forward, then yaw
            action[:, fwd] = self._stop_base_at_scene(action[:, fwd])
        a = super()._step_action(action)  # batched [B, D]
        start, _ = self.agent.controller.action_mapping["gripper"]
        self._update_grasp(-a[:, start].to(self.device).float())
        self._update_progress()
        return a
