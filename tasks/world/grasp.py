"""The suction grasp and the handle drives of the world, a mixin of FetchHomeEnv.

After each control step (batched tensors, no per-sub-env loop), where grip > 0 and
nothing is held, the ee (gripper_link) attaches to the object if within GRASP_DIST (0.15 m), else to
the fridge or drawer handle if within GRASP_DIST; grip <= 0 releases a handle, and the object unless
the task blocks its release (FetchHomeEnv.release_blocked: the env's release_rule). The object cannot be grasped
while it is enclosed: inside the fridge with the door below FRIDGE_OPEN_THRESHOLD, or inside the
cabinet carcass (the drawer not pulled out far enough to bring it out); the gripper passes through
the door and drawer panels (it ignores their collisions so that it can hold a handle), so without
this rule it could take the object through a closed door. A held object follows the ee
kinematically (its grasp-time pose relative to the ee is kept; velocities zeroed). A held handle
drives its joint: the ee's motion since the last step is projected onto the handle's direction of
motion (drawer: its slide axis, the grip breaks when the ee is more than HANDLE_BREAK_DIST from
the handle) or the door turns by the change of the ee's bearing about the hinge (the grip breaks when
the ee's distance from the hinge axis differs from the handle's by more than HANDLE_BREAK_DIST); the
joint's drive target moves by that amount (limited per step).

State it keeps on the env (made in FetchHomeEnv._after_reconfigure, reset per episode):
holding_obj / holding_fridge / holding_drawer, grasp_event / release_event (this step), hold_offset
(the object's pose in the ee frame at grasp time), fridge_target / drawer_target (the joint drive
targets), prev_ee (the ee position of the last step)."""
from __future__ import annotations

import torch
from mani_skill.utils.structs import Pose

from tasks.layout import DRAWER_OPEN_MAX, FRIDGE_OPEN_MAX

GRASP_DIST = 0.15
HANDLE_BREAK_DIST = 0.4
MAX_DRAWER_STEP = 0.05
MAX_DOOR_STEP = 0.12
# handle_hold "constraint": the largest change of an arm joint's drive target per step (rad) that
# pulls the ee back onto a held handle, and the damping of its least-squares step (m)
HOLD_MAX_JOINT_STEP = 0.1
HOLD_DAMPING = 0.05
HOLD_FD_STEP = 1e-3  # rad: the finite difference of the ee's Jacobian in the arm joints
# the collision bit the gripper links share with the door and drawer (they do not collide)
HANDLE_COLLISION_BIT = 28
# the collision bit every robot link carries where the world has no self-collision
SELF_COLLISION_BIT = 27


# The pose of an object that starts held, in the ee frame: the one a Rearrange-oracle pick from a
# table front leaves (measured), so Place starts in the state the main task reaches after picking.
HELD_OFFSET_EE = ((0.0165, -0.0884, 0.1052), (0.0184, 0.6943, 0.5538, 0.4593))


def _quat_mul(a, b):
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                        aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


class SuctionGrasp:
    """Grasp mechanics of FetchHomeEnv (see the module docstring)."""

    def _start_holding(self, env_idx, spawns) -> None:
        """Put the object in the gripper of the sub-envs env_idx, the arm at rest at the spawns
        [x, y, yaw]: its pose from the analytic ee rest pose (valid on GPU too, where link poses
        are stale until the next physics step)."""
        dev = self.device
        b = len(spawns)
        spawn = torch.tensor(spawns, dtype=torch.float32, device=dev)
        yaw = spawn[:, 2]
        c, s = torch.cos(yaw), torch.sin(yaw)
        r = self.ee_rest_base
        ee_p = torch.stack([spawn[:, 0] + c * r[0] - s * r[1], spawn[:, 1] + s * r[0] + c * r[1],
                            torch.full_like(yaw, float(r[2]))], 1)
        qyaw = torch.stack([torch.cos(yaw / 2), torch.zeros_like(yaw), torch.zeros_like(yaw), torch.sin(yaw / 2)], 1)
        ee_q = _quat_mul(qyaw, torch.tensor(self.rest_pose.ee_quat_base, device=dev).expand(b, 4))
        ee_pose = Pose.create_from_pq(ee_p, ee_q)
        off = Pose.create_from_pq(torch.tensor([HELD_OFFSET_EE[0]], device=dev).expand(b, 3),
                                  torch.tensor([HELD_OFFSET_EE[1]], device=dev).expand(b, 4))
        obj_pose = ee_pose * off
        obj_p = obj_pose.p
        mask = torch.zeros(self.num_envs, dtype=torch.bool, device=dev)
        mask[env_idx] = True
        self._set_object_pose(mask, obj_pose)
        hp, hq = self.hold_offset.p.clone(), self.hold_offset.q.clone()
        hp[env_idx], hq[env_idx] = off.p, off.q
        self.hold_offset = Pose.create_from_pq(hp, hq)
        self.holding_obj[env_idx] = True
        self.picked[env_idx] = True
        self.obj_start[env_idx] = obj_p
        self._invalidate()

    def _set_object_pose(self, mask: torch.Tensor, pose: Pose) -> None:
        """Put the object of the sub-envs in `mask` at `pose` (one row per sub-env of mask), at rest."""
        b, dev = pose.p.shape[0], self.device

        def setter(m):
            self.obj.set_pose(pose)
            self.obj.set_linear_velocity(torch.zeros(b, 3, device=dev))
            self.obj.set_angular_velocity(torch.zeros(b, 3, device=dev))
        self._set_masked(mask, setter)

    def holding_anything(self) -> torch.Tensor:
        """The ee holds the object or a handle (the state's holding sensor, state[:, 6])."""
        return self.holding_obj | self.holding_fridge | self.holding_drawer

    def _set_masked(self, mask: torch.Tensor, fn, known_nonempty: bool = False):
        """Run a setter on the sub-envs in `mask` only (GPU: through the scene reset mask).
        known_nonempty: the caller knows mask holds a sub-env (skips a host read)."""
        if not known_nonempty and not bool(mask.any()):
            return
        if self.gpu_sim_enabled:
            old = self.scene._reset_mask
            self.scene._reset_mask = mask
            fn(mask)
            self.scene._reset_mask = old
        else:
            fn(mask)

    def _apply_joint_targets(self, env_idx=None):
        """Push fridge_target / drawer_target of the sub-envs in env_idx (default all) to the joint
        drives. Through the articulation, not the joint: a merged joint's GPU setter indexes all B
        sub-scenes' joint slots and cannot take a subset of 2 .. B-1 of them."""
        jf, jc = self.fridge.active_joints[0], self.cabinet.active_joints[0]
        if env_idx is None:  # all: the scene's reset mask is all-true outside a reset; no mask to index with
            self.fridge.set_joint_drive_targets(self.fridge_target[:, None], joints=[jf])
            self.cabinet.set_joint_drive_targets(self.drawer_target[:, None], joints=[jc])
            return
        mask = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        mask[env_idx] = True

        def setter(m):
            self.fridge.set_joint_drive_targets(self.fridge_target[m][:, None], joints=[jf])
            self.cabinet.set_joint_drive_targets(self.drawer_target[m][:, None], joints=[jc])
        self._set_masked(mask, setter)

    def _update_grasp(self, grip: torch.Tensor):
        """One step of the grasp (see the module docstring): release, attach, the handle drives,
        then the held object's follow. On physx_cuda it makes one host read a step (see
        _may_apply); the writes to the simulator wait for it."""
        self._invalidate()
        ee = self.ee_pos
        want = grip > 0
        free = want & ~self.holding_anything()
        was_obj = self.holding_obj
        self.holding_obj = self.holding_obj & (want | self.release_blocked())
        self.holding_fridge = self.holding_fridge & want
        self.holding_drawer = self.holding_drawer & want
        self.release_event = was_obj & ~self.holding_obj
        self.grasp_event = torch.zeros_like(want)
        if self._may_apply(free):
            self._attach(free, ee)
        driving = self.holding_drawer | self.holding_fridge  # before this step's grip breaks
        if self._may_apply(self.holding_drawer):
            self._drive_drawer(ee)
        if self._may_apply(self.holding_fridge):
            self._drive_fridge(ee)
        if self.handle_hold == "constraint":
            held = self.holding_drawer | self.holding_fridge
            if self._may_apply(held):
                self._hold_ee_on_handle(held)
        drive, follow = torch.stack([driving.any(), self.holding_obj.any()]).tolist()
        if drive:
            self._apply_joint_targets()
        if follow:
            self._follow_held_object()
        if (drive or follow) and self.gpu_sim_enabled:  # push the writes to the GPU buffers (apply, then fetch)
            self.scene._gpu_apply_all()
            self.scene.px.gpu_update_articulation_kinematics()
            self.scene._gpu_fetch_all()
        self.prev_ee = ee

    def _may_apply(self, mask: torch.Tensor) -> bool:
        """Whether to compute a grasp step's part that takes effect where `mask` holds. Its
        result is masked either way, so this only chooses the cheaper route: on physx_cpu a host
        read is free and skipping pose arithmetic saves a quarter of a step; on physx_cuda the
        part is computed for every sub-scene rather than stall the batch on a read."""
        return self.gpu_sim_enabled or bool(mask.any())

    def _attach(self, free: torch.Tensor, ee: torch.Tensor) -> None:
        """Where the grip is on and nothing is held (free): the object within GRASP_DIST (unless
        enclosed), else the nearer handle within GRASP_DIST. Sets grasp_event and hold_offset."""
        d_obj = torch.linalg.norm(self.obj_pos - ee, dim=1)
        d_f = torch.linalg.norm(self.fridge_handle_pos() - ee, dim=1)
        d_d = torch.linalg.norm(self.drawer_handle_pos() - ee, dim=1)
        new_obj = free & (d_obj < GRASP_DIST) & ~self.obj_enclosed()
        new_f = free & ~new_obj & (d_f < GRASP_DIST) & (d_f <= d_d)
        new_d = free & ~new_obj & ~new_f & (d_d < GRASP_DIST)
        self.grasp_event = new_obj
        if self._may_apply(new_obj):
            off = self.ee_pose().inv() * self.obj_pose()
            self.hold_offset = Pose.create_from_pq(torch.where(new_obj[:, None], off.p, self.hold_offset.p),
                                                   torch.where(new_obj[:, None], off.q, self.hold_offset.q))
        self.holding_obj = self.holding_obj | new_obj
        self.holding_fridge = self.holding_fridge | new_f
        self.holding_drawer = self.holding_drawer | new_d

    def _drive_drawer(self, ee: torch.Tensor) -> None:
        """A held drawer handle: the drive target moves by the ee's motion along the slide axis;
        the grip breaks beyond HANDLE_BREAK_DIST from the handle."""
        step = ((ee - self.prev_ee) * self.geom.cabinet_axis).sum(1).clamp(-MAX_DRAWER_STEP, MAX_DRAWER_STEP)
        tgt = (self.drawer_target + step).clamp(0.0, DRAWER_OPEN_MAX)
        self.drawer_target = torch.where(self.holding_drawer, tgt, self.drawer_target)
        d_d = torch.linalg.norm(self.drawer_handle_pos() - ee, dim=1)
        self.holding_drawer = self.holding_drawer & (d_d < HANDLE_BREAK_DIST)

    def _drive_fridge(self, ee: torch.Tensor) -> None:
        """A held fridge handle: the door turns with the ee's bearing about the hinge (radial ee
        motion does nothing); the grip breaks where the ee's distance from the hinge axis differs
        from the handle's by more than HANDLE_BREAK_DIST."""
        a = (self.prev_ee - self.geom.fridge_hinge)[:, :2]
        b = (ee - self.geom.fridge_hinge)[:, :2]
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        dot = (a * b).sum(1)
        step = (self.geom.fridge_sign * torch.atan2(cross, dot)).clamp(-MAX_DOOR_STEP, MAX_DOOR_STEP)
        tgt = (self.fridge_target + step).clamp(0.0, FRIDGE_OPEN_MAX)
        self.fridge_target = torch.where(self.holding_fridge, tgt, self.fridge_target)
        self.holding_fridge = self.holding_fridge & \
            ((torch.linalg.norm(b, dim=1) - self.geom.fridge_handle_radius).abs() < HANDLE_BREAK_DIST)

    def _held_handle_target(self) -> torch.Tensor:
        """Where the held handle goes with this step's drive targets [B, 3] (the drawer's where no
        fridge handle is held): the door or drawer follows its target on the next physics step."""
        return torch.where(self.holding_fridge[:, None], self.fridge_handle_at(self.fridge_target),
                           self.drawer_handle_at(self.drawer_target))

    def _hold_ee_on_handle(self, held: torch.Tensor) -> None:
        """handle_hold "constraint": where a handle is held, move the arm's drive targets by a
        damped least-squares step toward putting the ee on the handle (each joint by at most
        HOLD_MAX_JOINT_STEP), as the point-to-point hold constraint of the setup the paper's
        numbers came from drags the arm along with the handle: motion of the base or arm away from
        the handle is taken up by the arm instead of pulling the ee off it."""
        from tasks.kinematic.fk import ARM_JOINTS, EE_LINK, FetchKinematics
        if getattr(self, "_hold_fk", None) is None:  # the twin's own FK model where there is one
            self._hold_fk = getattr(self, "kin", None) or FetchKinematics()
            self._hold_arm_q = torch.tensor([self._hold_fk.qindex[n] for n in ARM_JOINTS], device=self.device)
        q = self.robot_qpos.float()
        b, n = q.shape[0], len(ARM_JOINTS)
        qs = q[:, None, :].repeat(1, n + 1, 1)  # row 0: q; row 1 + j: q with arm joint j moved by HOLD_FD_STEP
        idx = self._hold_arm_q
        qs[:, 1:, idx] += HOLD_FD_STEP * torch.eye(n, device=q.device)
        p = self._hold_fk.link_poses(qs.reshape(b * (n + 1), -1), (EE_LINK,))[EE_LINK][0].reshape(b, n + 1, 3)
        jac = ((p[:, 1:] - p[:, :1]) / HOLD_FD_STEP).transpose(1, 2)  # [B, 3, 7]
        err = self._held_handle_target() - p[:, 0]
        jjt = jac @ jac.transpose(1, 2) + HOLD_DAMPING ** 2 * torch.eye(3, device=q.device)
        dq = (jac.transpose(1, 2) @ torch.linalg.solve(jjt, err[:, :, None]))[:, :, 0]
        dq = dq.clamp(-HOLD_MAX_JOINT_STEP, HOLD_MAX_JOINT_STEP) * held[:, None]
        self._shift_arm_target(dq)

    def _follow_held_object(self) -> None:
        """The held object follows the ee kinematically (its grasp-time offset), velocities zeroed."""
        tgt = self.ee_pose() * self.hold_offset

        def setter(m):
            if self.gpu_sim_enabled:
                p = tgt.p[m]
                self.obj.set_pose(Pose.create_from_pq(p, tgt.q[m]))
                self.obj.set_linear_velocity(torch.zeros_like(p))  # sized by p: no second host sync
                self.obj.set_angular_velocity(torch.zeros_like(p))
            else:
                self.obj.set_pose(tgt)
                self.obj.set_linear_velocity(self._zeros3)
                self.obj.set_angular_velocity(self._zeros3)
        self._set_masked(self.holding_obj, setter, known_nonempty=True)
        self._invalidate("obj", "objv")
