"""The few SAPIEN-shaped handles the scripted oracle (tasks/scripted/) and the world's mixins read,
served from the kinematic twin's tensors: the robot's joint positions, links, limits and a
pinocchio-like model (tasks/kinematic/fk.py), the arm controller's accumulated target, the tcp and
the object's pose. Read-only views: the twin's step and reset own the state."""
from __future__ import annotations

from types import SimpleNamespace

from tasks.kinematic.fk import ACTIVE_JOINTS, ARM_JOINTS, EE_LINK, FetchKinematics, PinocchioLike

# SAPIEN's links of the Fetch articulation, in its order (read from physx_cpu; the oracle indexes
# the pinocchio model's links by position in this list)
LINK_NAMES = ("root", "root_arm_1_link_1", "root_arm_1_link_2", "base_link", "r_wheel_link", "l_wheel_link",
              "torso_lift_link", "estop_link", "laser_link", "torso_fixed_link", "head_pan_link", "shoulder_pan_link",
              "bellows_link", "bellows_link2", "head_tilt_link", "shoulder_lift_link", "head_camera_link",
              "upperarm_roll_link", "head_camera_rgb_frame", "head_camera_depth_frame", "elbow_flex_link",
              "head_camera_rgb_optical_frame", "head_camera_depth_optical_frame", "forearm_roll_link",
              "wrist_flex_link", "wrist_roll_link", "gripper_link", "r_gripper_finger_link", "l_gripper_finger_link")


class KinematicRobot:
    def __init__(self, env, kin: FetchKinematics):
        self._env, self._kin = env, kin
        self.active_joints = [SimpleNamespace(name=n) for n in ACTIVE_JOINTS]
        self.links = [SimpleNamespace(name=n) for n in LINK_NAMES]
        self._limits = kin.qlimits()

    def get_qpos(self):
        return self._env.robot_qpos

    def get_links(self):
        return self.links

    def get_qlimits(self):
        return self._limits[None].expand(self._env.num_envs, -1, -1)

    def create_pinocchio_model(self) -> PinocchioLike:
        return PinocchioLike(self._kin, list(LINK_NAMES))


class _ArmController:
    def __init__(self, env):
        self._env = env

    @property
    def _target_qpos(self):
        return self._env.arm_target


class _Tcp:
    name = EE_LINK

    def __init__(self, env):
        self._env = env

    @property
    def pose(self):
        return self._env.ee_pose()


class KinematicAgent:
    """agent.robot, agent.controller.controllers["arm"], agent.tcp, ee_link_name, arm_joint_names."""

    ee_link_name = EE_LINK
    arm_joint_names = list(ARM_JOINTS)

    def __init__(self, env, kin: FetchKinematics):
        self.robot = KinematicRobot(env, kin)
        self.controller = SimpleNamespace(controllers={"arm": _ArmController(env)})
        self.tcp = _Tcp(env)


class KinematicObject:
    """obj.pose and obj.linear_velocity of the target object."""

    def __init__(self, env):
        self._env = env

    @property
    def pose(self):
        return self._env.obj_pose()

    @property
    def linear_velocity(self):
        return self._env.obj_vel
