"""Box proxies of the Fetch's links for the ray caster, so the head camera sees the robot's own
arm, gripper and body.

Each link's proxy is a few boxes in the link's frame, fitted to the collision mesh that
ManiSkill's Fetch URDF gives the link (mani_skill/assets/robots/fetch/fetch.urdf): the mesh is
cut into `slices` equal slabs along its longest axis and each slab gets the box that bounds the
mesh's surface inside it. The head's links are left out: the camera sits on the head's front face.
`robot_primitives(link_poses)` places the boxes of the links whose world poses [B, 7] (position,
quaternion w x y z, as ManiSkill's link.pose.raw_pose or the twin's forward kinematics give them)
are passed.
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from functools import lru_cache
from typing import Mapping

import numpy as np
import torch

from tasks.kinematic.primitives import Primitives, boxes_only, quat_to_matrix

# links the head camera cannot see from inside: it is mounted on head_tilt_link's front face
HEAD_LINKS = ("head_pan_link", "head_tilt_link")
DEFAULT_SLICES = 4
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


def _slab_boxes(points: np.ndarray, slices: int) -> tuple:
    """Axis-aligned boxes (centres [k, 3], half sizes [k, 3]) bounding `points` in `slices` equal
    slabs along the axis where they spread most."""
    lo, hi = points.min(0), points.max(0)
    axis = int(np.argmax(hi - lo))
    edges = np.linspace(lo[axis], hi[axis], slices + 1)
    centers, halves = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        sel = points[(points[:, axis] >= a) & (points[:, axis] <= b)]
        if len(sel) == 0:
            continue
        blo, bhi = sel.min(0), sel.max(0)
        blo[axis], bhi[axis] = a, b
        centers.append((blo + bhi) / 2)
        halves.append((bhi - blo) / 2)
    return np.array(centers), np.array(halves)


@lru_cache(maxsize=4)
def fetch_link_boxes(slices: int = DEFAULT_SLICES) -> dict:
    """link name -> (centres [k, 3], half sizes [k, 3]) of its proxy boxes in the link frame, for
    every link of the Fetch URDF with a collision mesh except the head's."""
    import trimesh

    if slices < 1:
        raise ValueError(f"slices must be >= 1, got {slices}")
    path = fetch_urdf_path()
    root = ET.parse(path).getroot()
    out = {}
    for link in root.findall("link"):
        name = link.get("name")
        pts = []
        for col in link.findall("collision"):
            mesh = col.find("geometry/mesh")
            if mesh is None:
                continue
            m = trimesh.load(os.path.join(os.path.dirname(path), mesh.get("filename")), force="mesh")
            p = np.concatenate([m.vertices, trimesh.sample.sample_surface(m, _SAMPLES, seed=0)[0]])
            o = col.find("origin")
            xyz = np.array([float(v) for v in o.get("xyz", "0 0 0").split()]) if o is not None else np.zeros(3)
            rpy = [float(v) for v in o.get("rpy", "0 0 0").split()] if o is not None else [0.0] * 3
            pts.append(p @ _rpy_matrix(rpy).T + xyz)
        if pts and name not in HEAD_LINKS:
            out[name] = _slab_boxes(np.concatenate(pts), slices)
    return out


def robot_primitives(link_poses: Mapping[str, torch.Tensor], slices: int = DEFAULT_SLICES) -> Primitives:
    """The proxy boxes of the links in `link_poses` (link name -> world pose [B, 7]) as primitives."""
    if not link_poses:
        raise ValueError("robot_link_poses is empty: pass the world pose [B, 7] of each link to draw")
    boxes = fetch_link_boxes(slices)
    unknown = sorted(set(link_poses) - set(boxes))
    if unknown:
        raise ValueError(f"no proxy for link(s) {unknown}; known links: {sorted(boxes)}")
    names = list(link_poses)
    poses = [torch.as_tensor(link_poses[n]).float() for n in names]
    B, dev = poses[0].shape[0], poses[0].device
    if any(tuple(p.shape) != (B, 7) for p in poses):
        raise ValueError(f"every link pose must be [B, 7]; got {[tuple(p.shape) for p in poses]}")
    counts = [len(boxes[n][0]) for n in names]
    pose = torch.stack(poses, 1).repeat_interleave(torch.tensor(counts, device=dev), dim=1)  # [B, N, 7]
    c_local = torch.tensor(np.concatenate([boxes[n][0] for n in names]), dtype=torch.float32, device=dev)
    half = torch.tensor(np.concatenate([boxes[n][1] for n in names]), dtype=torch.float32, device=dev)
    rot = quat_to_matrix(pose[..., 3:])
    center = pose[..., :3] + (rot @ c_local[None, :, :, None])[..., 0]
    n = center.shape[1]
    return boxes_only(center, rot, half.expand(B, n, 3), torch.ones(B, n, dtype=torch.bool, device=dev))
