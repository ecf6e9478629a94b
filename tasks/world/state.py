"""Batched reads of the world's state (a mixin of FetchHomeEnv): robot, object, receptacle joints
and handles, the ee's rest position, and the enclosure / open tests. Reads are cached until the
state changes (a control step, a reset, a held object being moved), which keeps the per-step
Python cost low on physx_cpu."""
from __future__ import annotations

import torch

from tasks.catalog import RECEPTACLE_IDS

FRIDGE, CABINET = RECEPTACLE_IDS["fridge"], RECEPTACLE_IDS["cabinet"]
FRIDGE_OPEN_THRESHOLD = 1.22
DRAWER_OPEN_THRESHOLD = 0.45


class StateReads:
    """State accessors of FetchHomeEnv (see the module docstring)."""

    def _cached(self, key, fn):
        c = self._snap
        v = c.get(key)
        if v is None:
            v = c[key] = fn()
        return v

    def _invalidate(self, *keys):
        if not keys:
            self._snap = {}
        for k in keys:
            self._snap.pop(k, None)

    def ee_pose(self):
        """The ee (tcp, gripper_link) pose [B] (a ManiSkill Pose); the one read of it from the simulator."""
        return self.agent.tcp.pose

    def obj_pose(self):
        """The target object's pose [B] (a ManiSkill Pose); the one read of it from the simulator."""
        return self.obj.pose

    @property
    def ee_pos(self) -> torch.Tensor:
        return self._cached("ee", lambda: self.ee_pose().p)

    @property
    def robot_qpos(self) -> torch.Tensor:
        return self._cached("qpos", lambda: self.agent.robot.get_qpos())

    @property
    def base_pose(self) -> torch.Tensor:
        return self.robot_qpos[:, 0:3]

    @property
    def obj_pos(self) -> torch.Tensor:
        return self._cached("obj", lambda: self.obj_pose().p)

    @property
    def obj_vel(self) -> torch.Tensor:
        return self._cached("objv", lambda: self.obj.linear_velocity)

    @property
    def fridge_qpos(self) -> torch.Tensor:
        return self._cached("fq", lambda: self.fridge.get_qpos()[:, 0])

    @property
    def drawer_qpos(self) -> torch.Tensor:
        return self._cached("dq", lambda: self.cabinet.get_qpos()[:, 0])

    def fridge_handle_at(self, door: torch.Tensor) -> torch.Tensor:
        """Analytic: the handle [B, 3] with the door at angle `door` [B]; it turns about the hinge
        (sign = hinge side)."""
        g = self.geom
        ang = g.fridge_handle_bearing + g.fridge_sign * door
        return torch.stack([g.fridge_hinge[:, 0] + g.fridge_handle_radius * torch.cos(ang),
                            g.fridge_hinge[:, 1] + g.fridge_handle_radius * torch.sin(ang), g.fridge_hinge[:, 2]], 1)

    def drawer_handle_at(self, drawer: torch.Tensor) -> torch.Tensor:
        """The drawer's handle [B, 3] with the drawer pulled out by `drawer` [B] (m)."""
        return self.geom.drawer_handle_closed + self.geom.cabinet_axis * drawer[:, None]

    def fridge_handle_pos(self) -> torch.Tensor:
        return self._cached("fh", lambda: self.fridge_handle_at(self.fridge_qpos))

    def drawer_handle_pos(self) -> torch.Tensor:
        return self._cached("dh", lambda: self.drawer_handle_at(self.drawer_qpos))

    def receptacle_handle_pos(self) -> torch.Tensor:
        """Handle of the object's receptacle (fridge or drawer; the drawer for open receptacles)."""
        return torch.where((self.receptacle == FRIDGE)[:, None], self.fridge_handle_pos(), self.drawer_handle_pos())

    def ee_rest_world(self) -> torch.Tensor:
        """World position of the ee at its rest configuration for the current base pose."""
        base = self.base_pose
        c, s = torch.cos(base[:, 2]), torch.sin(base[:, 2])
        r = self.ee_rest_base
        return torch.stack([base[:, 0] + c * r[0] - s * r[1], base[:, 1] + s * r[0] + c * r[1],
                            torch.full_like(base[:, 0], r[2])], 1)

    @property
    def holding(self) -> torch.Tensor:
        return self.holding_obj

    @staticmethod
    def _inside(box: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        """pos [B, 3] within the footprint and height of the layout piece box [B, 7]."""
        dx, dy = pos[:, 0] - box[:, 0], pos[:, 1] - box[:, 1]
        lx = box[:, 2] * dx + box[:, 3] * dy  # the piece's local frame (front = +x)
        ly = -box[:, 3] * dx + box[:, 2] * dy
        return (lx.abs() < box[:, 4]) & (ly.abs() < box[:, 5]) & (pos[:, 2] > 0.0) & (pos[:, 2] < box[:, 6])

    def obj_enclosed(self) -> torch.Tensor:
        """The object is out of the gripper's reach behind a panel: in the fridge with the door
        closed (below the open threshold), or in the cabinet carcass (a drawer object leaves it as
        the drawer is pulled out)."""
        p = self.obj_pos
        in_fridge = self._inside(self.geom.fridge_box, p) & (self.fridge_qpos < FRIDGE_OPEN_THRESHOLD)
        return in_fridge | self._inside(self.geom.cabinet_box, p)

    def receptacle_joint_to_open(self) -> torch.Tensor:
        """How far the object's receptacle joint is from its open threshold (rad or m; 0 once past
        it, and for open surfaces)."""
        f = (FRIDGE_OPEN_THRESHOLD - self.fridge_qpos).clamp(min=0.0)
        d = (DRAWER_OPEN_THRESHOLD - self.drawer_qpos).clamp(min=0.0)
        rec = self.receptacle
        return torch.where(rec == FRIDGE, f, torch.where(rec == CABINET, d, torch.zeros_like(f)))

    def receptacle_open(self) -> torch.Tensor:
        """The object's receptacle open now (True for open surfaces)."""
        fo = self.fridge_qpos >= FRIDGE_OPEN_THRESHOLD
        do = self.drawer_qpos >= DRAWER_OPEN_THRESHOLD
        rec = self.receptacle
        return torch.where(rec == FRIDGE, fo, torch.where(rec == CABINET, do, torch.ones_like(fo)))

