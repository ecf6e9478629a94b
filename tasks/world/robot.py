"""The world's robot: ManiSkill's Fetch as `fetch_suction` (one head camera; the world's own
`suction_ctrl` controller, with joint targets clamped to the limits, beside every control mode of
ManiSkill's Fetch, unchanged) and its start configuration (torso, head tilt, arm rest pose)."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from mani_skill.agents.controllers import (PDBaseForwardVelControllerConfig, PDJointPosControllerConfig,
                                           PDJointPosMimicControllerConfig)
from mani_skill.agents.controllers.pd_joint_pos import PDJointPosController
from mani_skill.agents.registration import register_agent
from mani_skill.agents.robots.fetch.fetch import Fetch
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils.structs import Pose

from tasks.catalog import REST_POSE_NAMES

TORSO = 0.30
HEAD_TILT = 0.65
# arm rest configuration (shoulder_pan, shoulder_lift, upperarm_roll, elbow_flex, forearm_roll,
# wrist_flex, wrist_roll): ee in front of the body above the base, clear of furniture
ARM_REST = (1.32, 1.40, -0.20, 1.72, 0.0, 1.66, 0.0)
# ee (gripper_link) position in the base frame at ARM_REST with TORSO (measured; see tests)
EE_REST_BASE = (0.052, -0.129, 1.037)


@dataclass(frozen=True)
class RestPose:
    """An arm rest configuration: the joints the episode starts in and the arm returns to, and the
    ee (gripper_link) pose it gives in the base frame with TORSO (measured on physx_cpu; tests
    check both against the simulator). `reach`: how far (m) the arm extends horizontally from the
    base centre, its links' thickness included; a spawn must leave that much floor clear ahead."""

    arm: tuple
    ee_base: tuple
    ee_quat_base: tuple  # (w, x, y, z)
    reach: float


# "tucked": ours since the start (ARM_REST above, the ee over the base). "forward": the resting
# position of the setup the paper's numbers came from, the ee at (0.5, 0, 1.0) m in the base frame,
# the arm ahead at counter height; its joints are a damped least-squares solution from that setup's
# arm start joints (docs/fidelity.md, row 4).
REST_POSES = {
    "tucked": RestPose(arm=ARM_REST, ee_base=EE_REST_BASE, ee_quat_base=(-0.52318, -0.45981, 0.50311, -0.51161),
                       reach=0.0),
    "forward": RestPose(arm=(-0.237, -0.921, 0.244, 1.300, 0.096, 1.749, 0.005), ee_base=(0.5001, -0.0003, 1.0000),
                        ee_quat_base=(0.48869, 0.09191, 0.86372, 0.08203), reach=0.75),
}
assert tuple(REST_POSES) == REST_POSE_NAMES
BASE_YAW_SCALE = 1.5
# The arm controller's largest joint step per control step (rad); the env scales the policy's arm
# action to its own `arm_step` (<= this), so one controller serves every step size.
MAX_ARM_STEP = 0.1
# The world's own controller and action (the paper's 10-D action; tasks/world/__init__.py).
SUCTION_CTRL = "suction_ctrl"
# The control modes of ManiSkill's Fetch (mani_skill/agents/robots/fetch/fetch.py) that the world
# runs, with Fetch's own controllers, ranges and action layouts (tests/tasks/test_control_modes.py).
FETCH_MODES = ("pd_joint_delta_pos", "pd_joint_pos", "pd_ee_delta_pos", "pd_ee_delta_pose", "pd_joint_target_delta_pos",
               "pd_ee_target_delta_pos", "pd_ee_target_delta_pose", "pd_joint_vel", "pd_joint_delta_pos_vel",
               "pd_joint_delta_pos_stiff_body")
# Fetch's other modes, which fail on stock Fetch too (mani-skill 3.0.1), so the world refuses them.
REFUSED_FETCH_MODES = {
    "pd_ee_delta_pose_align": "its 'ee_align' frame raises in ManiSkill's PDEEPoseController.compute_target_pose",
    "pd_joint_pos_vel": "it scales [-1, 1] to the joint limits, infinite for Fetch's roll joints, so targets are NaN",
}
CONTROL_MODES = (SUCTION_CTRL,) + FETCH_MODES
# The head camera "fetch_head": on head_camera_link with an identity offset, camera_size square images;
# fov vertical (rad), near / far clip planes (m). The kinematic twin's ray caster uses the same.
HEAD_CAMERA_LINK = "head_camera_link"
HEAD_CAMERA = dict(fov=1.6, near=0.01, far=10.0)
GRIPPER_LINKS = ("gripper_link", "l_gripper_finger_link", "r_gripper_finger_link", "wrist_roll_link")


class ClampedDeltaJointPosController(PDJointPosController):
    """ManiSkill's accumulating delta-target joint controller, with the stored target clamped to the
    joint limits after each action. Unclamped, deltas pushed past a limit wind the target up beyond
    it: the joint then stays at its limit until as many opposite deltas have unwound the excess, a
    state the policy cannot observe."""

    _limits = None

    def set_action(self, action):
        super().set_action(action)
        self._clamp_and_drive(self._target_qpos)

    def shift_target(self, delta: torch.Tensor) -> None:
        """Move the stored target by delta [B, D] outside an action (world.handle_hold
        "constraint"), clamped and pushed to the drives as an action's delta is."""
        self._clamp_and_drive(self._target_qpos + delta)

    def _clamp_and_drive(self, target: torch.Tensor) -> None:
        if self._limits is None:
            lim = self.articulation.get_qlimits()[0, self.active_joint_indices]
            self._limits = (lim[:, 0].to(target.device), lim[:, 1].to(target.device))
        self._target_qpos = torch.maximum(torch.minimum(target, self._limits[1]), self._limits[0])
        self.set_drive_targets(self._target_qpos)


@dataclass
class ClampedDeltaJointPosControllerConfig(PDJointPosControllerConfig):
    controller_cls = ClampedDeltaJointPosController


@register_agent()
class SuctionFetch(Fetch):
    """ManiSkill's Fetch with one head camera, the `suction_ctrl` controller (arm target-delta joint
    PD, open fingers, torso/head at absolute targets, base forward/yaw velocity) and Fetch's own
    control modes (FETCH_MODES)."""

    uid = "fetch_suction"
    camera_size = 64

    @property
    def _sensor_configs(self):
        return [CameraConfig(uid="fetch_head", pose=Pose.create_from_pq([0, 0, 0], [1, 0, 0, 0]),
                             width=self.camera_size, height=self.camera_size, entity_uid=HEAD_CAMERA_LINK,
                             **HEAD_CAMERA)]

    @property
    def _controller_configs(self):
        arm = ClampedDeltaJointPosControllerConfig(self.arm_joint_names, -MAX_ARM_STEP, MAX_ARM_STEP,
                                                   self.arm_stiffness, self.arm_damping, self.arm_force_limit,
                                                   use_delta=True, use_target=True)
        grip = PDJointPosMimicControllerConfig(self.gripper_joint_names, -0.01, 0.05, self.gripper_stiffness,
                                               self.gripper_damping, self.gripper_force_limit,
                                               mimic={"r_gripper_finger_joint": {"joint": "l_gripper_finger_joint"}})
        body = PDJointPosControllerConfig(self.body_joint_names, None, None, 1e5, 1e4, 1e5, normalize_action=False)
        base = PDBaseForwardVelControllerConfig(self.base_joint_names, lower=[-1, -BASE_YAW_SCALE],
                                                upper=[1, BASE_YAW_SCALE], damping=1000, force_limit=500)
        fetch = super()._controller_configs  # Fetch's modes, a fresh copy each call
        return {SUCTION_CTRL: dict(arm=arm, gripper=grip, body=body, base=base), **{m: fetch[m] for m in FETCH_MODES}}


def controller_targets(controller) -> dict:
    """Copies of the accumulated targets of an agent's controllers: joint targets (the arm's
    use_target) and the ee controllers' target pose (Fetch's pd_ee_target_* modes)."""
    subs = getattr(controller, "controllers", {})
    kept = {(name, attr): getattr(c, attr).clone() for name, c in subs.items()
            for attr in ("_start_qpos", "_target_qpos") if isinstance(getattr(c, attr, None), torch.Tensor)}
    kept.update({(name, "_target_pose"): c._target_pose.raw_pose.clone() for name, c in subs.items()
                 if isinstance(getattr(c, "_target_pose", None), Pose)})
    return kept


def restore_controller_targets(controller, kept: dict, running: torch.Tensor) -> None:
    """Put the targets of controller_targets() back in the sub-envs where `running` holds."""
    subs = controller.controllers
    for (name, attr), old in kept.items():
        cur = getattr(subs[name], attr)
        (cur.raw_pose if attr == "_target_pose" else cur)[running] = old[running]
