"""Batched forward kinematics of ManiSkill's Fetch, read from ManiSkill's own robot description
(mani_skill/assets/robots/fetch/fetch.urdf, parsed with the standard library).

`FetchKinematics.link_poses(qpos, links)` takes the robot's joint positions [B, 15] in SAPIEN's
active-joint order (ACTIVE_JOINTS: the base's x / y / yaw joints first) and returns each link's
world pose (position [B, 3], rotation matrix [B, 3, 3]); the robot's root stands at the world
origin, as in the world (FetchHomeEnv places the robot at the identity pose and moves it through
the base joints). `PinocchioLike` gives the three calls of SAPIEN's pinocchio model that the
scripted oracle uses (FK, link pose, link-local Jacobian), computed from the same chain.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

# SAPIEN's active joints of the Fetch articulation, in qpos order (read from physx_cpu; a test
# checks it against the physx env).
ACTIVE_JOINTS = ("root_x_axis_joint", "root_y_axis_joint", "root_z_rotation_joint", "torso_lift_joint",
                 "head_pan_joint", "shoulder_pan_joint", "head_tilt_joint", "shoulder_lift_joint",
                 "upperarm_roll_joint", "elbow_flex_joint", "forearm_roll_joint", "wrist_flex_joint",
                 "wrist_roll_joint", "r_gripper_finger_joint", "l_gripper_finger_joint")
ARM_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "upperarm_roll_joint", "elbow_flex_joint",
              "forearm_roll_joint", "wrist_flex_joint", "wrist_roll_joint")
EE_LINK = "gripper_link"


def fetch_urdf_path() -> Path:
    import mani_skill

    return Path(mani_skill.__file__).parent / "assets" / "robots" / "fetch" / "fetch.urdf"


def _rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(y) Ry(p) Rx(r)."""
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


@dataclass(frozen=True)
class Joint:
    name: str
    kind: str  # revolute | continuous | prismatic | fixed
    parent: str
    child: str
    origin_p: np.ndarray  # [3] in the parent link's frame
    origin_r: np.ndarray  # [3, 3]
    axis: np.ndarray  # [3] in the joint (child) frame
    lower: float = -math.inf  # joint limits (continuous joints: none)
    upper: float = math.inf


def parse_urdf(path) -> dict:
    """child link name -> the Joint that carries it."""
    root = ET.parse(str(path)).getroot()
    joints = {}
    for j in root.findall("joint"):
        o = j.find("origin")
        xyz = [float(v) for v in (o.get("xyz", "0 0 0").split() if o is not None else "0 0 0".split())]
        rpy = [float(v) for v in (o.get("rpy", "0 0 0").split() if o is not None else "0 0 0".split())]
        ax = j.find("axis")
        axis = [float(v) for v in (ax.get("xyz").split() if ax is not None else "1 0 0".split())]
        child = j.find("child").get("link")
        lim = j.find("limit")
        lo, hi = -math.inf, math.inf
        if j.get("type") in ("revolute", "prismatic") and lim is not None:
            lo, hi = float(lim.get("lower", "-inf")), float(lim.get("upper", "inf"))
        joints[child] = Joint(j.get("name"), j.get("type"), j.find("parent").get("link"), child,
                              np.array(xyz), _rpy_matrix(*rpy), np.array(axis) / max(np.linalg.norm(axis), 1e-12),
                              lo, hi)
    return joints


def matrix_to_quat(R: torch.Tensor) -> torch.Tensor:
    """Rotation matrices [..., 3, 3] -> unit quaternions [..., 4] (w, x, y, z), w >= 0."""
    from mani_skill.utils.geometry.rotation_conversions import matrix_to_quaternion

    q = matrix_to_quaternion(R)
    return torch.where(q[..., :1] < 0, -q, q)


class FetchKinematics:
    """The Fetch chain from the URDF; batched FK on any torch device (see the module docstring)."""

    def __init__(self, urdf=None):
        self.joints = parse_urdf(urdf or fetch_urdf_path())
        self.qindex = {n: i for i, n in enumerate(ACTIVE_JOINTS)}
        self._chains = {}
        self._tensors = {}

    def qlimits(self) -> torch.Tensor:
        """[15, 2] lower / upper limits of ACTIVE_JOINTS (inf for continuous joints), as SAPIEN's get_qlimits."""
        by_name = {j.name: j for j in self.joints.values()}
        return torch.tensor([[by_name[n].lower, by_name[n].upper] for n in ACTIVE_JOINTS], dtype=torch.float32)

    def chain(self, link: str) -> list:
        """The joints from the root to `link`, root first."""
        if link not in self._chains:
            out, cur = [], link
            while cur in self.joints:
                out.append(self.joints[cur])
                cur = self.joints[cur].parent
            if cur != "root":
                raise ValueError(f"link {link!r} is not in the Fetch URDF (its chain ends at {cur!r})")
            self._chains[link] = out[::-1]
        return self._chains[link]

    def _consts(self, dt, dev) -> dict:
        """Per joint: origin p, origin R, axis, and the axis' cross-product matrix K and K @ K, as tensors."""
        key = (dt, str(dev))
        if key not in self._tensors:
            out = {}
            for j in self.joints.values():
                x, y, z = j.axis.tolist()
                K = torch.tensor([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]], dtype=dt, device=dev)
                out[j.child] = (torch.as_tensor(j.origin_p, dtype=dt, device=dev),
                                torch.as_tensor(j.origin_r, dtype=dt, device=dev),
                                torch.as_tensor(j.axis, dtype=dt, device=dev), K, K @ K)
            self._tensors[key] = out
        return self._tensors[key]

    def link_poses(self, qpos: torch.Tensor, links) -> dict:
        """{link: (p [B, 3], R [B, 3, 3])} in the world for the joint positions qpos [B, 15]."""
        B, dt, dev = qpos.shape[0], qpos.dtype, qpos.device
        consts = self._consts(dt, dev)
        eye = torch.eye(3, dtype=dt, device=dev)
        cache = {"root": (torch.zeros(B, 3, dtype=dt, device=dev), eye.expand(B, 3, 3))}
        out = {}
        for link in links:
            for j in self.chain(link):
                if j.child in cache:
                    continue
                p, R = cache[j.parent]
                op, orr, ax, K, K2 = consts[j.child]
                p = p + R @ op
                R = R @ orr
                if j.kind in ("revolute", "continuous"):
                    a = qpos[:, self.qindex[j.name], None, None]
                    R = R @ (eye + torch.sin(a) * K + (1 - torch.cos(a)) * K2)  # Rodrigues
                elif j.kind == "prismatic":
                    p = p + (R @ ax) * qpos[:, self.qindex[j.name], None]
                cache[j.child] = (p, R)
            out[link] = cache[link]
        return out


class _NpPose:
    def __init__(self, p, q):
        self.p, self.q = p, q


class PinocchioLike:
    """The calls of SAPIEN's PinocchioModel the scripted oracle makes, for one robot (numpy,
    float64): compute_forward_kinematics(q), get_link_pose(i) (.p, .q as w, x, y, z) and
    compute_single_link_local_jacobian(q, i) ([6, 15], rows: linear then angular velocity, in the
    link's own frame, as pinocchio's LOCAL Jacobian)."""

    def __init__(self, kin: FetchKinematics, link_names: list):
        self.kin, self.link_names = kin, list(link_names)
        self._q = np.zeros(len(ACTIVE_JOINTS))
        self._rots = {}

    def _walk(self, q, link):
        """(p, R, [(column, kind, joint point, joint axis)]) of `link` at q (world, numpy)."""
        p, R, cols = np.zeros(3), np.eye(3), []
        for j in self.kin.chain(link):
            p = p + R @ j.origin_p
            R = R @ j.origin_r
            if j.kind == "fixed":
                continue
            k = self.kin.qindex[j.name]
            axis = R @ j.axis
            cols.append((k, j.kind, p.copy(), axis))
            if j.kind == "prismatic":
                p = p + axis * q[k]
            else:
                x, y, z = j.axis
                K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
                R = R @ (np.eye(3) + math.sin(q[k]) * K + (1 - math.cos(q[k])) * (K @ K))
        return p, R, cols

    def compute_forward_kinematics(self, q) -> None:
        self._q = np.asarray(q, dtype=np.float64)

    def get_link_pose(self, i: int) -> _NpPose:
        p, R, _ = self._walk(self._q, self.link_names[i])
        quat = matrix_to_quat(torch.as_tensor(R)).numpy()
        return _NpPose(p, quat)

    def compute_single_link_local_jacobian(self, q, i: int) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64)
        p, R, cols = self._walk(q, self.link_names[i])
        J = np.zeros((6, len(ACTIVE_JOINTS)))
        for k, kind, jp, axis in cols:
            if kind == "prismatic":
                J[:3, k] = axis
            else:
                J[:3, k] = np.cross(axis, p - jp)
                J[3:, k] = axis
        return np.concatenate([R.T @ J[:3], R.T @ J[3:]])
