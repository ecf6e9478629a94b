"""The scene geometry of the kinematic twin, per layout, as tensors: the static boxes the arm
collides with (tasks.world.shapes.static_parts, the same boxes physx builds), the footprints the base
collides with (the layout's pieces and the room's walls) and the surfaces a released object lands
on (receptacle tops, the fridge's shelf and floor, the drawer's bottom, the obstacles' tops).
`SceneTensors.rows(layouts)` stacks the rows of B layouts (each layout's rows are made once)."""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields

import torch

from tasks import layout as L
from tasks.world.shapes import static_parts

PIECES = ("counter", "table", "side_table", "bin", "plant", "cabinet", "fridge")
# surfaces a dropped object can land on: the piece tops (bin and plant included), the fridge's inside
# floor and shelf, the drawer's bottom (rows of `surface`, in this order; see surfaces_of)
SURFACES = ("counter", "table", "side_table", "bin", "plant", "cabinet_top", "fridge_floor", "fridge_shelf",
            "drawer")
DRAWER_ROW = SURFACES.index("drawer")
FRIDGE_FOOT, CABINET_FOOT = PIECES.index("fridge"), PIECES.index("cabinet")
# m: how far the closed fridge door with its handle, and the closed drawer's handle, reach out of
# their piece's box on its front (local +x) side (tasks/world/shapes.py: door_parts, drawer_parts).
# The base's footprints include them while the door / drawer is closed (within CLOSED_MAX of its
# closed position: rad, m), as a navmesh baked with them closed would; once it opens, the moving
# door or drawer is met physically and the footprint is the piece's box alone.
FRONT_PROTRUSION = {"fridge": 0.003 + L.FRIDGE_DOOR_T + 0.05, "cabinet": 0.05}  # hinge gap + door + handle
CLOSED_MAX = {"fridge": 0.1, "cabinet": 0.02}
BASE_RADIUS = 0.3  # m: Fetch's base footprint (the base_link's collision mesh reaches ~0.28 m)


@dataclass(frozen=True)
class SceneTensors:
    box_c: torch.Tensor  # [B, K, 3] static box centres
    box_cs: torch.Tensor  # [B, K, 2] cos, sin of the box yaw
    box_h: torch.Tensor  # [B, K, 3] half sizes
    foot: torch.Tensor  # [B, P, 6] piece footprints: x, y, cos, sin, half depth, half width (door, drawer closed)
    foot_open: torch.Tensor  # [B, P, 6] the same with the fridge's and cabinet's boxes alone (opened)
    room: torch.Tensor  # [B, 2] room half width, half depth (the walls' inner faces)
    surface: torch.Tensor  # [B, S, 7] x, y, cos, sin, half x, half y, top z (the drawer's at closed)
    drawer_axis: torch.Tensor  # [B, 2] the drawer's slide direction (xy)

    @classmethod
    def rows(cls, layouts, device) -> "SceneTensors":
        per = [_layout_rows(lay.seed) for lay in layouts]
        return cls(**{f.name: torch.stack([p[f.name] for p in per]).to(device) for f in fields(cls)})

    def put(self, i: int, lay) -> None:
        """Replace row i with layout `lay`'s (in place)."""
        r = _layout_rows(lay.seed)
        for f in fields(self):
            getattr(self, f.name)[i] = r[f.name].to(getattr(self, f.name).device)


@functools.lru_cache(maxsize=None)
def _layout_rows(seed: int) -> dict:
    lay = L.make_layout(seed)
    boxes = static_parts(lay)  # each box is turned about z only (quat = (cos yaw/2, 0, 0, sin yaw/2))
    c = torch.tensor([b.center for b in boxes], dtype=torch.float32)
    yaw = torch.tensor([2.0 * math.atan2(b.quat[3], b.quat[0]) for b in boxes], dtype=torch.float32)
    h = torch.tensor([b.half for b in boxes], dtype=torch.float32)
    foot, foot_open = [], []
    for k in PIECES:
        p = lay.pieces[k]
        front = FRONT_PROTRUSION.get(k, 0.0)  # the footprint reaches out to the closed door / drawer handle
        x, y = p.to_world([front / 2, 0.0])
        foot.append([float(x), float(y), math.cos(p.yaw), math.sin(p.yaw), p.size[0] / 2 + front / 2, p.size[1] / 2])
        foot_open.append([p.x, p.y, math.cos(p.yaw), math.sin(p.yaw), p.size[0] / 2, p.size[1] / 2])
    return dict(box_c=c, box_cs=torch.stack([torch.cos(yaw), torch.sin(yaw)], 1), box_h=h,
                foot=torch.tensor(foot, dtype=torch.float32), foot_open=torch.tensor(foot_open, dtype=torch.float32),
                room=torch.tensor([lay.width / 2, lay.depth / 2], dtype=torch.float32),
                surface=torch.tensor(surfaces_of(lay), dtype=torch.float32),
                drawer_axis=torch.tensor([math.cos(lay.pieces["cabinet"].yaw), math.sin(lay.pieces["cabinet"].yaw)]))


def surfaces_of(lay) -> list:
    """The rows of SURFACES for a layout: [x, y, cos, sin, half x, half y, top z]."""
    out = []

    def rect(p, lx, hx, hy, z):
        c, s = math.cos(p.yaw), math.sin(p.yaw)
        xy = p.to_world([lx, 0.0])
        out.append([float(xy[0]), float(xy[1]), c, s, hx, hy, z])

    for k in ("counter", "table", "side_table", "bin", "plant", "cabinet"):
        p = lay.pieces[k]
        rect(p, 0.0, p.size[0] / 2, p.size[1] / 2, float(p.size[2]))
    f = lay.pieces["fridge"]
    d, w, _ = f.size
    t = L.FRIDGE_WALL
    rect(f, t / 2, d / 2 - t / 2, w / 2 - t, 0.2)  # the fridge's inside floor (top of its bottom box)
    rect(f, 0.0, d / 2 - t, w / 2 - t, L.FRIDGE_SHELF_Z)
    cab = lay.pieces["cabinet"]
    dd, cw, _ = cab.size
    rect(cab, dd / 2 - L.DRAWER_DEPTH / 2 - 0.02, L.DRAWER_DEPTH / 2, cw / 2 - 0.045, L.DRAWER_BOTTOM_Z)
    return out


def _local(px, py, x, y, c, s):
    dx, dy = px - x, py - y
    return c * dx + s * dy, -s * dx + c * dy


def base_footprints(g: SceneTensors, fridge_q: torch.Tensor, drawer_q: torch.Tensor) -> torch.Tensor:
    """[B, P, 6] the footprints the base meets with the fridge door at fridge_q [B] (rad) and the
    drawer at drawer_q [B] (m): the closed door's and handle's reach (FRONT_PROTRUSION) only while
    each is closed (CLOSED_MAX)."""
    opened = torch.zeros(g.foot.shape[:2], dtype=torch.bool, device=g.foot.device)
    opened[:, FRIDGE_FOOT] = fridge_q > CLOSED_MAX["fridge"]
    opened[:, CABINET_FOOT] = drawer_q > CLOSED_MAX["cabinet"]
    return torch.where(opened[..., None], g.foot_open, g.foot)


def base_overlap(xy: torch.Tensor, radius: float, g: SceneTensors, foot: torch.Tensor | None = None) -> torch.Tensor:
    """[B] m: how deep the base circle at xy [B, 2] reaches into a piece's footprint (`foot`, from
    base_footprints; default: every door and drawer closed) or past a wall (the deepest; 0 where it
    is clear of all)."""
    f = g.foot if foot is None else foot
    lx, ly = _local(xy[:, None, 0], xy[:, None, 1], f[..., 0], f[..., 1], f[..., 2], f[..., 3])
    qx = (lx.abs() - f[..., 4]).clamp(min=0.0)
    qy = (ly.abs() - f[..., 5]).clamp(min=0.0)
    in_piece = (radius - torch.sqrt(qx * qx + qy * qy)).max(1).values
    out_room = (xy.abs() - (g.room - radius)).max(1).values
    return torch.maximum(in_piece, out_room).clamp(min=0.0)


def base_hits(xy: torch.Tensor, radius: float, g: SceneTensors, foot: torch.Tensor | None = None) -> torch.Tensor:
    """[B] the base circle at xy [B, 2] overlaps a piece's footprint (see base_overlap) or a wall."""
    return base_overlap(xy, radius, g, foot) > 0


def spheres_hit(centres: torch.Tensor, radii: torch.Tensor, g: SceneTensors) -> torch.Tensor:
    """[B] any sphere (centres [B, N, 3], radii [N]) overlaps a static box."""
    c = centres[:, :, None]  # [B, N, 1, 3]
    bc, cs, h = g.box_c[:, None], g.box_cs[:, None], g.box_h[:, None]  # [B, 1, K, ...]
    lx, ly = _local(c[..., 0], c[..., 1], bc[..., 0], bc[..., 1], cs[..., 0], cs[..., 1])
    lz = c[..., 2] - bc[..., 2]
    q = torch.stack([lx.abs() - h[..., 0], ly.abs() - h[..., 1], lz.abs() - h[..., 2]], -1).clamp(min=0.0)
    d2 = (q * q).sum(-1)  # [B, N, K]
    return (d2 < (radii * radii)[None, :, None]).any(2).any(1)


def surface_below(pos: torch.Tensor, bottom: torch.Tensor, drawer_q: torch.Tensor, g: SceneTensors) -> torch.Tensor:
    """[B] the height of the highest surface under the object centre pos [B, 3] that is not above
    its bottom (bottom [B], + 2 cm), the floor (0) where none; the drawer's bottom moves with drawer_q [B]."""
    s = g.surface.clone()
    s[:, DRAWER_ROW, 0:2] = s[:, DRAWER_ROW, 0:2] + g.drawer_axis * drawer_q[:, None]
    lx, ly = _local(pos[:, None, 0], pos[:, None, 1], s[..., 0], s[..., 1], s[..., 2], s[..., 3])
    under = (lx.abs() <= s[..., 4]) & (ly.abs() <= s[..., 5]) & (s[..., 6] <= bottom[:, None] + 0.02)
    z = torch.where(under, s[..., 6], torch.zeros_like(s[..., 6]))
    return z.max(1).values


def in_drawer(pos: torch.Tensor, drawer_q: torch.Tensor, g: SceneTensors) -> torch.Tensor:
    """[B] pos [B, 3] lies over the drawer's bottom (the drawer at drawer_q [B])."""
    s = g.surface[:, DRAWER_ROW]
    xy = s[:, 0:2] + g.drawer_axis * drawer_q[:, None]
    lx, ly = _local(pos[:, 0], pos[:, 1], xy[:, 0], xy[:, 1], s[:, 2], s[:, 3])
    return (lx.abs() <= s[:, 4]) & (ly.abs() <= s[:, 5]) & (pos[:, 2] < L.DRAWER_BOTTOM_Z + L.DRAWER_WALL_H + 0.15)


def sphere_push(centres: torch.Tensor, radii: torch.Tensor, g: SceneTensors) -> torch.Tensor:
    """[B, 2] the horizontal displacement that takes the spheres (centres [B, N, 3], radii [N]) out
    of the static boxes they overlap: per sphere the deepest box's contact normal (in the xy plane)
    times the overlap depth, summed over the spheres (0 where none overlaps)."""
    c = centres[:, :, None]
    bc, cs, h = g.box_c[:, None], g.box_cs[:, None], g.box_h[:, None]
    lx, ly = _local(c[..., 0], c[..., 1], bc[..., 0], bc[..., 1], cs[..., 0], cs[..., 1])
    lz = c[..., 2] - bc[..., 2]
    loc = torch.stack([lx, ly, lz], -1)
    closest = torch.maximum(torch.minimum(loc, h), -h)
    diff = loc - closest  # [B, N, K, 3] box frame, zero inside the box
    dist = diff.norm(dim=-1)
    depth = (radii[None, :, None] - dist).clamp(min=0.0)
    nxy = diff[..., 0:2] / dist.clamp(min=1e-9)[..., None]  # the normal's horizontal part (box frame)
    # to the world: rotate by the box yaw
    wx = cs[..., 0] * nxy[..., 0] - cs[..., 1] * nxy[..., 1]
    wy = cs[..., 1] * nxy[..., 0] + cs[..., 0] * nxy[..., 1]
    push = torch.stack([wx, wy], -1) * depth[..., None]  # [B, N, K, 2]
    k = depth.argmax(2, keepdim=True)  # the deepest box per sphere
    return torch.gather(push, 2, k[..., None].expand(-1, -1, 1, 2)).squeeze(2).sum(1)
