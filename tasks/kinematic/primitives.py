"""The scene's primitives as batched tensors, for the ray caster (tasks/kinematic/raycast.py).

`SceneGeometry.of(layouts, device)` takes the shapes of every sub-scene's bodies from
tasks/world/shapes.py (the lists scene.py builds the SAPIEN bodies from) once per set of layouts:
the static room, furniture and carcasses in the world frame, the fridge door's and the drawer's
boxes in their link frames, the ground. `SceneGeometry.primitives(door_angle, drawer_pos,
obj_pose, obj_category)` places the moving parts for one step and returns a `Primitives`: oriented
boxes and cylinders padded to a common count per sub-scene, with a validity mask.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Sequence

import torch

from tasks.layout import Layout
from tasks.objects import CATEGORIES
from tasks.world import shapes

# ManiSkill's ground visual (build_ground(floor_width=30) in tasks/world/env.py): a 30 x 30 m
# square at z = 0 centred on the origin; a thin box whose top face is that square.
GROUND_HALF = (15.0, 15.0, 0.005)


def quat_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """Unit quaternions [..., 4] (w, x, y, z) -> rotation matrices [..., 3, 3]."""
    q = q / q.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    m = torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                     2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                     2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)
    return m.reshape(q.shape[:-1] + (3, 3))


def yaw_matrix(yaw: torch.Tensor) -> torch.Tensor:
    """Rotations about +z by yaw [...] -> [..., 3, 3]."""
    c, s = torch.cos(yaw), torch.sin(yaw)
    o, z = torch.ones_like(c), torch.zeros_like(c)
    return torch.stack([c, -s, z, s, c, z, z, z, o], -1).reshape(yaw.shape + (3, 3))


@dataclass(frozen=True)
class Primitives:
    """Oriented boxes and cylinders of B sub-scenes, world frame (each primitive's local frame:
    rotation `*_rot` (world from local) about its centre; a cylinder's axis is its local z)."""

    box_center: torch.Tensor  # [B, N, 3]
    box_rot: torch.Tensor  # [B, N, 3, 3]
    box_half: torch.Tensor  # [B, N, 3]
    box_valid: torch.Tensor  # [B, N] bool
    cyl_center: torch.Tensor  # [B, M, 3]
    cyl_rot: torch.Tensor  # [B, M, 3, 3]
    cyl_radius: torch.Tensor  # [B, M]
    cyl_half_len: torch.Tensor  # [B, M]
    cyl_valid: torch.Tensor  # [B, M] bool

    @property
    def batch_size(self) -> int:
        return self.box_center.shape[0]

    def cat(self, other: "Primitives") -> "Primitives":
        """Both sets of primitives in one (the same batch)."""
        if other.batch_size != self.batch_size:
            raise ValueError(f"cannot join primitives of {self.batch_size} and {other.batch_size} sub-scenes")
        return Primitives(*(torch.cat([a, b], 1) for a, b in zip(self.fields(), other.fields())))

    def fields(self) -> tuple:
        return (self.box_center, self.box_rot, self.box_half, self.box_valid, self.cyl_center, self.cyl_rot,
                self.cyl_radius, self.cyl_half_len, self.cyl_valid)

    def rows(self, idx: torch.Tensor) -> "Primitives":
        """The primitives of the sub-scenes idx [k] (long indices) only."""
        return Primitives(*(f[idx] for f in self.fields()))


def boxes_only(center, rot, half, valid) -> Primitives:
    """Primitives holding these boxes and no cylinder."""
    B, dev = center.shape[0], center.device
    return Primitives(center, rot, half, valid, torch.zeros(B, 0, 3, device=dev), torch.zeros(B, 0, 3, 3, device=dev),
                      torch.zeros(B, 0, device=dev), torch.zeros(B, 0, device=dev),
                      torch.zeros(B, 0, dtype=torch.bool, device=dev))


def cylinders_only(center, rot, radius, half_len, valid) -> Primitives:
    """Primitives holding these cylinders and no box."""
    B, dev = center.shape[0], center.device
    return Primitives(torch.zeros(B, 0, 3, device=dev), torch.zeros(B, 0, 3, 3, device=dev),
                      torch.zeros(B, 0, 3, device=dev), torch.zeros(B, 0, dtype=torch.bool, device=dev),
                      center, rot, radius, half_len, valid)


def _padded(rows: list, width: int, fill: list) -> list:
    return [r + [fill] * (width - len(r)) for r in rows]


def _part_rows(parts: Sequence[shapes.BoxPart]) -> tuple:
    return [list(p.center) for p in parts], [list(p.quat) for p in parts], [list(p.half) for p in parts]


class SceneGeometry:
    """The primitives of B built layouts (one per sub-scene); static ones cached, moving ones
    placed per call from the joint values and object poses."""

    def __init__(self, layouts: Sequence[Layout], device="cpu"):
        if len(layouts) == 0:
            raise ValueError("SceneGeometry needs at least one layout")
        self.layouts, self.device = list(layouts), torch.device(device)
        f = dict(dtype=torch.float32, device=self.device)
        stat = [shapes.static_parts(lay) for lay in layouts]
        n = max(len(s) for s in stat) + 1  # + the ground
        c, q, h, valid = [], [], [], []
        for parts in stat:
            pc, pq, ph = _part_rows(parts)
            pc.append([0.0, 0.0, -GROUND_HALF[2]])
            pq.append(list(shapes.IDENTITY_Q))
            ph.append(list(GROUND_HALF))
            valid.append([True] * len(pc) + [False] * (n - len(pc)))
            c.append(pc)
            q.append(pq)
            h.append(ph)
        self.static = boxes_only(torch.tensor(_padded(c, n, [0.0] * 3), **f),
                                 quat_to_matrix(torch.tensor(_padded(q, n, [1.0, 0, 0, 0]), **f)),
                                 torch.tensor(_padded(h, n, [0.0] * 3), **f),
                                 torch.tensor(valid, dtype=torch.bool, device=self.device))
        # moving parts: boxes in their link frames, and each link's frame at joint value 0
        self.door_local = self._link_boxes([shapes.door_parts(lay) for lay in layouts])
        self.drawer_local = self._link_boxes([shapes.drawer_parts(lay) for lay in layouts])
        fr = [shapes.articulation_root(l, "fridge") for l in layouts]
        cb = [shapes.articulation_root(l, "cabinet") for l in layouts]
        self.fridge_root = (torch.tensor([p for p, _ in fr], **f),
                            quat_to_matrix(torch.tensor([r for _, r in fr], **f)))
        self.cabinet_root = (torch.tensor([p for p, _ in cb], **f),
                             quat_to_matrix(torch.tensor([r for _, r in cb], **f)))
        self.hinge_point = torch.tensor([shapes.door_joint(l)[0] for l in layouts], **f)  # in the fridge root frame
        self.hinge_sign = torch.tensor([float(l.pieces["fridge"].hinge_side) for l in layouts], **f)
        self.cat_is_box = torch.tensor([c.shape == "box" for c in CATEGORIES], dtype=torch.bool, device=self.device)
        self.cat_half = torch.tensor([c.dims if c.shape == "box" else (c.dims[0], c.dims[0], c.dims[1])
                                      for c in CATEGORIES], **f)

    def _link_boxes(self, parts: list) -> tuple:
        """(centres [B, n, 3], rotations [B, n, 3, 3], half sizes [B, n, 3]) of one link's boxes."""
        c, q, h = (torch.tensor(r, dtype=torch.float32, device=self.device) for r in zip(*map(_part_rows, parts)))
        return c, quat_to_matrix(q), h

    @classmethod
    def of(cls, layouts: Sequence[Layout], device="cpu") -> "SceneGeometry":
        return cls(layouts, device)

    # the per-sub-scene tensors besides the static boxes (tuples hold several)
    _ROW_FIELDS = ("door_local", "drawer_local", "fridge_root", "cabinet_root", "hinge_point", "hinge_sign")

    def repeat(self, batch: int) -> "SceneGeometry":
        """`batch` copies of sub-scene 0 on this geometry's device, to be changed row by row with put()."""
        def rep(t: torch.Tensor) -> torch.Tensor:
            return t[:1].expand(batch, *t.shape[1:]).clone()

        out = copy.copy(self)
        out.layouts = [self.layouts[0]] * int(batch)
        out.static = Primitives(*(rep(t) for t in self.static.fields()))
        for name in self._ROW_FIELDS:
            v = getattr(self, name)
            setattr(out, name, tuple(rep(t) for t in v) if isinstance(v, tuple) else rep(v))
        return out

    def put(self, i: int, row: "SceneGeometry") -> None:
        """Sub-scene i takes the layout of `row`'s sub-scene 0 (a one-layout geometry, any device):
        its static boxes (the padding widened where it holds more) and its door, drawer and
        articulation frames. The other sub-scenes are unchanged."""
        n_row, n = row.static.box_center.shape[1], self.static.box_center.shape[1]
        if n_row > n:  # widen every sub-scene's padding with invalid boxes
            B, k = self.batch_size, n_row - n
            pad = boxes_only(torch.zeros(B, k, 3, device=self.device),
                             torch.eye(3, device=self.device).expand(B, k, 3, 3),
                             torch.zeros(B, k, 3, device=self.device),
                             torch.zeros(B, k, dtype=torch.bool, device=self.device))
            self.static = self.static.cat(pad)
        s, r = self.static, row.static
        for dst, src in ((s.box_center, r.box_center), (s.box_rot, r.box_rot), (s.box_half, r.box_half),
                         (s.box_valid, r.box_valid)):
            dst[i, :n_row] = src[0]
        s.box_valid[i, n_row:] = False
        for name in self._ROW_FIELDS:
            dst, src = getattr(self, name), getattr(row, name)
            for d, t in (zip(dst, src) if isinstance(dst, tuple) else ((dst, src),)):
                d[i] = t[0]
        self.layouts[i] = row.layouts[0]

    @property
    def batch_size(self) -> int:
        return len(self.layouts)

    def _check(self, name: str, t: torch.Tensor, shape: tuple) -> torch.Tensor:
        t = torch.as_tensor(t, device=self.device)
        if tuple(t.shape) != shape:
            raise ValueError(f"{name} has shape {tuple(t.shape)}, expected {shape}")
        return t

    def door_pose(self, door_angle: torch.Tensor) -> tuple:
        """World (position [B, 3], rotation [B, 3, 3]) of the door link at hinge angles [B] (rad):
        the hinge frame turned by hinge_side * angle about z (the joint axis, shapes.door_joint)."""
        p0, r0 = self.fridge_root
        rot = r0 @ yaw_matrix(self.hinge_sign * door_angle.float())
        return p0 + (r0 @ self.hinge_point[..., None])[..., 0], rot

    def drawer_pose(self, drawer_pos: torch.Tensor) -> tuple:
        """World (position [B, 3], rotation [B, 3, 3]) of the drawer link slid out by drawer_pos [B] (m)
        along the cabinet's x (the prismatic joint's identity frames)."""
        p0, r0 = self.cabinet_root
        return p0 + r0[..., :, 0] * drawer_pos.float()[:, None], r0

    @staticmethod
    def _place(local: tuple, pos: torch.Tensor, rot: torch.Tensor) -> tuple:
        c, r, h = local
        return pos[:, None] + (rot[:, None] @ c[..., None])[..., 0], rot[:, None] @ r, h

    def primitives(self, door_angle: torch.Tensor, drawer_pos: torch.Tensor, obj_pose: torch.Tensor,
                   obj_category: torch.Tensor) -> Primitives:
        """Every primitive of the B sub-scenes for one state: door hinge angles [B] (rad), drawer
        slide positions [B] (m), object poses [B, 7] or [B, K, 7] (position, quaternion w x y z) and
        their categories [B] or [B, K] (indices into tasks.objects.CATEGORIES)."""
        B = self.batch_size
        door_angle = self._check("door_angle", door_angle, (B,))
        drawer_pos = self._check("drawer_pos", drawer_pos, (B,))
        obj_pose = torch.as_tensor(obj_pose, device=self.device).float()
        if obj_pose.ndim == 2:
            obj_pose = obj_pose[:, None]
        K = obj_pose.shape[1] if obj_pose.ndim == 3 else -1
        obj_pose = self._check("obj_pose", obj_pose, (B, K, 7))
        obj_category = torch.as_tensor(obj_category, device=self.device).long()
        obj_category = self._check("obj_category", obj_category[:, None] if obj_category.ndim == 1 else obj_category,
                                   (B, K))
        if ((obj_category < 0) | (obj_category >= len(CATEGORIES))).any():
            raise ValueError(f"obj_category must lie in [0, {len(CATEGORIES)}), got {obj_category.tolist()}")
        dc, dr, dh = self._place(self.door_local, *self.door_pose(door_angle))
        wc, wr, wh = self._place(self.drawer_local, *self.drawer_pose(drawer_pos))
        oc, orot = obj_pose[..., :3], quat_to_matrix(obj_pose[..., 3:])
        half = self.cat_half[obj_category]
        is_box = self.cat_is_box[obj_category]
        ones = torch.ones(B, dc.shape[1] + wc.shape[1], dtype=torch.bool, device=self.device)
        moving = Primitives(torch.cat([dc, wc, oc], 1), torch.cat([dr, wr, orot], 1), torch.cat([dh, wh, half], 1),
                            torch.cat([ones, is_box], 1), oc, orot, half[..., 0], half[..., 2], ~is_box)
        return self.static.cat(moving)
