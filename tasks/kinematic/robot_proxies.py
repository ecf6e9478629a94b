"""Proxies of the Fetch's links (boxes and cylinders) for the ray caster, so the head camera sees
the robot's own arm, gripper and body.

Each link's proxy is a few primitives in the link's frame, fitted to the visual mesh that
ManiSkill's Fetch URDF gives the link (mani_skill/assets/robots/fetch/fetch.urdf), the one SAPIEN's
camera renders (the collision meshes are coarser hulls, which drew the arm held ahead 2+ cm nearer
than SAPIEN on 17.5% of the head camera's pixels): the mesh is cut into `slices` equal slabs along
its longest axis and each slab gets the box, or the cylinder along that axis, that bounds the
mesh's surface inside it (the one of smaller cross-section: the cylinder for the round arm links).
The head's links are left out: the camera sits on the head's front face. The .dae visual meshes
are read with pycollada, through trimesh. `robot_primitives(link_poses)` places the proxies of the
links whose world poses [B, 7] (position, quaternion w x y z, as ManiSkill's link.pose.raw_pose or
the twin's forward kinematics give them) are passed.
"""
from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from typing import Mapping

import numpy as np
import torch

from tasks.kinematic.primitives import Primitives, quat_to_matrix

# links the head camera cannot see from inside: it is mounted on head_tilt_link's front face
HEAD_LINKS = ("head_pan_link", "head_tilt_link")
DEFAULT_SLICES = 16  # 4 / 8 / 16 / 32: 88.6% / 92.7% / 95.1% / 95.9% of the pixels at the forward rest
_SAMPLES = 20000


def fetch_urdf_path() -> str:
    from mani_skill import PACKAGE_ASSET_DIR

    return os.path.join(PACKAGE_ASSET_DIR, "robots", "fetch", "fetch.urdf")


def _rpy_matrix(rpy) -> np.ndarray:
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


# rotations taking a cylinder's local axis (z) onto the link frame's x, y or z axis
_AXIS_TURN = (np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]]), np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]]), np.eye(3))


@dataclass(frozen=True)
class LinkProxy:
    """One link's proxy in its frame: boxes (centres [k, 3], half sizes [k, 3], axis-aligned) and
    cylinders (centres [m, 3], rotations [m, 3, 3] whose z is the axis, radii [m], half lengths [m])."""

    box_center: np.ndarray
    box_half: np.ndarray
    cyl_center: np.ndarray
    cyl_rot: np.ndarray
    cyl_radius: np.ndarray
    cyl_half_len: np.ndarray


def _slabs(points: np.ndarray, slices: int) -> LinkProxy:
    """`points` cut into `slices` equal slabs along the axis where they spread most; each slab
    bounded by its axis-aligned box or by a cylinder along the slab axis, whichever has the smaller
    cross-section."""
    lo, hi = points.min(0), points.max(0)
    axis = int(np.argmax(hi - lo))
    i, j = [k for k in range(3) if k != axis]
    edges = np.linspace(lo[axis], hi[axis], slices + 1)
    boxes, cyls = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        sel = points[(points[:, axis] >= a) & (points[:, axis] <= b)]
        if len(sel) == 0:
            continue
        blo, bhi = sel.min(0), sel.max(0)
        blo[axis], bhi[axis] = a, b
        center, half = (blo + bhi) / 2, (bhi - blo) / 2
        radius = float(np.sqrt(((sel[:, i] - center[i]) ** 2 + (sel[:, j] - center[j]) ** 2).max()))
        if math.pi * radius ** 2 < 4 * half[i] * half[j]:
            cyls.append((center, radius, half[axis]))
        else:
            boxes.append((center, half))
    return LinkProxy(np.array([c for c, _ in boxes]).reshape(-1, 3), np.array([h for _, h in boxes]).reshape(-1, 3),
                     np.array([c for c, _, _ in cyls]).reshape(-1, 3),
                     np.repeat(_AXIS_TURN[axis][None], len(cyls), 0),
                     np.array([r for _, r, _ in cyls]), np.array([h for _, _, h in cyls]))


@lru_cache(maxsize=4)
def fetch_link_proxies(slices: int = DEFAULT_SLICES) -> dict:
    """link name -> its LinkProxy, for every link of the Fetch URDF with a visual mesh except
    the head's."""
    import trimesh

    if slices < 1:
        raise ValueError(f"slices must be >= 1, got {slices}")
    path = fetch_urdf_path()
    root = ET.parse(path).getroot()
    out = {}
    for link in root.findall("link"):
        name = link.get("name")
        pts = []
        for vis in link.findall("visual"):
            mesh = vis.find("geometry/mesh")
            if mesh is None:
                continue
            m = trimesh.load(os.path.join(os.path.dirname(path), mesh.get("filename")), force="mesh")
            p = np.concatenate([m.vertices, trimesh.sample.sample_surface(m, _SAMPLES, seed=0)[0]])
            o = vis.find("origin")
            xyz = np.array([float(v) for v in o.get("xyz", "0 0 0").split()]) if o is not None else np.zeros(3)
            rpy = [float(v) for v in o.get("rpy", "0 0 0").split()] if o is not None else [0.0] * 3
            pts.append(p @ _rpy_matrix(rpy).T + xyz)
        if pts and name not in HEAD_LINKS:
            out[name] = _slabs(np.concatenate(pts), slices)
    return out


def robot_primitives(link_poses: Mapping[str, torch.Tensor], slices: int = DEFAULT_SLICES) -> Primitives:
    """The proxies of the links in `link_poses` (link name -> world pose [B, 7]) as primitives."""
    if not link_poses:
        raise ValueError("robot_link_poses is empty: pass the world pose [B, 7] of each link to draw")
    proxies = fetch_link_proxies(slices)
    unknown = sorted(set(link_poses) - set(proxies))
    if unknown:
        raise ValueError(f"no proxy for link(s) {unknown}; known links: {sorted(proxies)}")
    names = list(link_poses)
    poses = [torch.as_tensor(link_poses[n]).float() for n in names]
    B, dev = poses[0].shape[0], poses[0].device
    if any(tuple(p.shape) != (B, 7) for p in poses):
        raise ValueError(f"every link pose must be [B, 7]; got {[tuple(p.shape) for p in poses]}")
    f = dict(dtype=torch.float32, device=dev)

    def placed(field: str) -> tuple:
        """World centres [B, n, 3] and link rotations [B, n, 3, 3] of every proxy's `field` parts."""
        counts = torch.tensor([len(getattr(proxies[n], field)) for n in names], device=dev)
        pose = torch.stack(poses, 1).repeat_interleave(counts, dim=1)  # [B, n, 7]
        local = torch.tensor(np.concatenate([getattr(proxies[n], field) for n in names]), **f)
        rot = quat_to_matrix(pose[..., 3:])
        return pose[..., :3] + (rot @ local[None, :, :, None])[..., 0], rot

    def cat(field: str) -> torch.Tensor:
        return torch.tensor(np.concatenate([getattr(proxies[n], field) for n in names]), **f)

    bc, br = placed("box_center")
    cc, cr = placed("cyl_center")
    nb, nc = bc.shape[1], cc.shape[1]
    return Primitives(bc, br, cat("box_half").expand(B, nb, 3), torch.ones(B, nb, dtype=torch.bool, device=dev),
                      cc, cr @ cat("cyl_rot"), cat("cyl_radius").expand(B, nc), cat("cyl_half_len").expand(B, nc),
                      torch.ones(B, nc, dtype=torch.bool, device=dev))
