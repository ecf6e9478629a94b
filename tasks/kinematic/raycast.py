"""Batched depth images by ray casting the scene's primitives (tasks/kinematic/primitives.py), as
the world's head camera sees them (SAPIEN's pinhole camera through ManiSkill's depth texture).

The camera model is SAPIEN's: pose in the SAPIEN convention (x forward, y left, z up), square
pixels, `fov` the vertical field of view (fy = fx = (height / 2) / tan(fov / 2)), principal point
at the image centre (cx = width / 2, cy = height / 2), pixel (u, v) sampled at its centre
(u + 0.5, v + 0.5), v down the image. Depth is the distance along the optical (forward) axis, not
the ray length, as ManiSkill's "depth" is (minus the OpenGL camera-frame z). Points nearer than
`near` or farther than `far` along that axis are clipped, and a pixel that hits nothing reads 0,
as SAPIEN's position texture gives the background. ManiSkill turns the depth into int16
millimetres by truncation (`(z * 1000).to(torch.int16)`), so `render_depth` returns metres in
whole millimetres truncated the same way (`quantize=False` gives the exact hit depth).

Each primitive is cast only on the image tiles (TILE x TILE pixels) it can reach: its oriented
box (a cylinder's bounding box) tested against each tile's frustum planes, a conservative cull,
so the image is the same as without it. Everything is batched over the (camera, primitive, tile)
triples and their pixels; the only Python loop runs over chunks of triples, to bound memory.
"""
from __future__ import annotations

import math
from typing import Mapping, Optional

import torch

from tasks.kinematic.primitives import Primitives, quat_to_matrix
from tasks.kinematic.robot_proxies import robot_primitives
from tasks.observations import depth_mm_to_m

# the image is cast in square tiles of TILE x TILE pixels, each against the primitives in its view
TILE = 8
# elements of the [chunk, 3, pixels of a tile] working tensors
_CHUNK_ELEMENTS = 1 << 21
_EPS = 1e-12


def _ray_grid(cols: int, rows: int, width: int, height: int, fov: float, device) -> torch.Tensor:
    """Rays [rows, cols, 3] of the first rows x cols pixels of a width x height image (more than
    the image's own where rows > height or cols > width: the grid runs on past its edges)."""
    f = (height / 2) / math.tan(fov / 2)
    u = (torch.arange(cols, dtype=torch.float32, device=device) + 0.5 - width / 2) / f
    v = (torch.arange(rows, dtype=torch.float32, device=device) + 0.5 - height / 2) / f
    vv, uu = torch.meshgrid(v, u, indexing="ij")
    return torch.stack([torch.ones_like(uu), -uu, -vv], -1)


def camera_rays(width: int, height: int, fov: float, device="cpu") -> torch.Tensor:
    """Ray directions [H, W, 3] in the camera frame (x forward, y left, z up), scaled so their
    forward component is 1: a hit at ray parameter t lies at depth t."""
    if width < 1 or height < 1:
        raise ValueError(f"image size must be positive, got {width} x {height}")
    if not 0.0 < fov < math.pi:
        raise ValueError(f"fov must lie in (0, pi) rad, got {fov}")
    return _ray_grid(width, height, width, height, fov, device)


def _tiles(width: int, height: int, fov: float, device) -> tuple:
    """The image's rays in TILE x TILE tiles: directions [T, 3, TILE * TILE] (camera frame, the
    image padded to whole tiles beyond its right and bottom edges) and each tile's bounds
    [T, 4] = (a0, a1, b0, b1) of a = -y / x (rightwards) and b = -z / x (downwards) over its rays."""
    hp, wp = -(-height // TILE) * TILE, -(-width // TILE) * TILE
    grid = _ray_grid(wp, hp, width, height, fov, device)
    tiles = grid.reshape(hp // TILE, TILE, wp // TILE, TILE, 3).permute(0, 2, 4, 1, 3).reshape(-1, 3, TILE * TILE)
    a, b = -tiles[:, 1], -tiles[:, 2]
    return tiles.contiguous(), torch.stack([a.amin(1), a.amax(1), b.amin(1), b.amax(1)], 1)


def _visible(cam_pos, cam_rot, center, rot, half, valid, bounds, near: float, far: float) -> torch.Tensor:
    """[B, N, T] mask of the oriented boxes (centre [B, N, 3], rotation [B, N, 3, 3], half sizes
    [B, N, 3]) not wholly outside one of each tile's frustum planes (the four planes through the
    camera that bound the tile's rays, near and far): a conservative cull, what it drops cannot be
    hit by the tile's rays."""
    rt = cam_rot.transpose(-1, -2)[:, None]
    c = (rt @ (center - cam_pos[:, None])[..., None])[..., 0]  # centres in the camera frame
    axes = (rt @ rot) * half[..., None, :]  # the boxes' half axes (columns) in the camera frame
    x, y, z = (c[..., i, None] for i in range(3))
    ax, ay, az = (axes[..., i, :, None] for i in range(3))  # [B, N, 3, 1]
    a0, a1, b0, b1 = bounds.unbind(1)
    reach_x = ax.abs().sum(-2)

    def outside(nx, ny_or_nz, comp, dist):  # the box's farthest point along the plane normal < 0
        return nx * x + dist + ((nx * ax + ny_or_nz * comp).abs().sum(-2)) < 0

    return valid[..., None] & (x + reach_x >= near) & (x - reach_x <= far) & \
        ~outside(-a0, -1.0, ay, -y) & ~outside(a1, 1.0, ay, y) & ~outside(-b0, -1.0, az, -z) & ~outside(b1, 1.0, az, z)


def _local_frames(cam_pos, cam_rot, center, rot) -> tuple:
    """Per (sub-scene, primitive): the camera's position [B, N, 3] and rotation [B, N, 3, 3] in the
    primitive's frame, which turn camera-frame rays into the primitive's frame."""
    rt = rot.transpose(-1, -2)  # local from world
    return (rt @ (cam_pos[:, None] - center)[..., None])[..., 0], rt @ cam_rot[:, None]


def _safe(d: torch.Tensor) -> torch.Tensor:
    return torch.where(d.abs() < _EPS, torch.full_like(d, _EPS), d)


def _hit_boxes(ol, dl, half, near: float) -> torch.Tensor:
    """Entry parameter [K, P] of the slab test (K boxes, half sizes [K, 3]), inf where the ray misses
    or enters before near."""
    inv = 1.0 / _safe(dl)
    a = -ol * inv
    b = (half[..., None] * inv).abs()
    tmin = (a - b).amax(1)
    tmax = (a + b).amin(1)
    return torch.where((tmin <= tmax) & (tmin >= near), tmin, torch.full_like(tmin, math.inf))


def _hit_cylinders(ol, dl, radius, half_len, near: float) -> torch.Tensor:
    """Entry parameter [K, P] of capped cylinders (axis = local z, radius [K], half length [K]),
    inf where the ray misses or enters before near."""
    r, hl = radius[:, None], half_len[:, None]
    ox, oy, oz = ol[:, 0], ol[:, 1], ol[:, 2]
    dx, dy, dz = dl.unbind(1)
    a = dx * dx + dy * dy
    b = ox * dx + oy * dy
    c = ox * ox + oy * oy - r * r
    disc = b * b - a * c
    t_side = (-b - torch.sqrt(disc.clamp(min=0.0))) / a.clamp(min=_EPS)
    z_side = oz + t_side * dz
    side = (disc >= 0) & (a > _EPS) & (z_side.abs() <= hl) & (t_side >= near)
    inf = torch.full_like(t_side, math.inf)
    best = torch.where(side, t_side, inf)
    dzs = _safe(dz)
    for cap in (hl, -hl):
        t = (cap - oz) / dzs
        x, y = ox + t * dx, oy + t * dy
        ok = (x * x + y * y <= r * r) & (t >= near) & (dz.abs() >= _EPS)
        best = torch.minimum(best, torch.where(ok, t, inf))
    return best


def _nearest(best, cam_pos, cam_rot, tiles, mask, center, rot, hit, near: float, *shape) -> None:
    """Lower best [B * T, TILE * TILE] to the nearest hit of the primitives on the tiles where mask
    [B, N, T] holds, in chunks of (sub-scene, primitive, tile) triples."""
    T = tiles.shape[0]
    pos, turn = _local_frames(cam_pos, cam_rot, center, rot)
    bi, ni, ti = mask.nonzero(as_tuple=True)
    step = max(1, _CHUNK_ELEMENTS // (3 * tiles.shape[2]))
    for s in range(0, len(bi), step):
        b, n, k = bi[s:s + step], ni[s:s + step], ti[s:s + step]
        m, r = turn[b, n], tiles[k]  # [K, 3, 3], [K, 3, P]
        dl = m[:, :, 0, None] * r[:, None, 0] + m[:, :, 1, None] * r[:, None, 1] + m[:, :, 2, None] * r[:, None, 2]
        t = hit(pos[b, n][..., None], dl, *(x[b, n] for x in shape), near)
        best.scatter_reduce_(0, (b * T + k)[:, None].expand_as(t), t, "amin")


def cast_depth(prims: Primitives, cam_pos: torch.Tensor, cam_quat: torch.Tensor, width: int, height: int, fov: float,
               near: float, far: float) -> torch.Tensor:
    """Exact depth [B, H, W] (metres along the camera's forward axis) of the nearest primitive hit
    per pixel; 0 where nothing lies within [near, far]."""
    B = prims.batch_size
    cam_pos = torch.as_tensor(cam_pos, device=prims.box_center.device).float()
    cam_quat = torch.as_tensor(cam_quat, device=prims.box_center.device).float()
    if tuple(cam_pos.shape) != (B, 3) or tuple(cam_quat.shape) != (B, 4):
        raise ValueError(f"cam_pos / cam_quat must be [{B}, 3] / [{B}, 4] for {B} sub-scenes, got "
                         f"{tuple(cam_pos.shape)} / {tuple(cam_quat.shape)}")
    if not 0.0 < near < far:
        raise ValueError(f"need 0 < near < far, got near={near}, far={far}")
    camera_rays(width, height, fov)  # checks the image size and fov
    tiles, bounds = _tiles(width, height, fov, cam_pos.device)
    cam_rot = quat_to_matrix(cam_quat)
    T = tiles.shape[0]
    t = torch.full((B * T, tiles.shape[2]), math.inf, device=cam_pos.device)
    mask = _visible(cam_pos, cam_rot, prims.box_center, prims.box_rot, prims.box_half, prims.box_valid, bounds, near,
                    far)
    _nearest(t, cam_pos, cam_rot, tiles, mask, prims.box_center, prims.box_rot, _hit_boxes, near, prims.box_half)
    if prims.cyl_center.shape[1]:
        bound = torch.stack([prims.cyl_radius, prims.cyl_radius, prims.cyl_half_len], -1)  # the cylinders' boxes
        mask = _visible(cam_pos, cam_rot, prims.cyl_center, prims.cyl_rot, bound, prims.cyl_valid, bounds, near, far)
        _nearest(t, cam_pos, cam_rot, tiles, mask, prims.cyl_center, prims.cyl_rot, _hit_cylinders, near,
                 prims.cyl_radius, prims.cyl_half_len)
    hp, wp = -(-height // TILE) * TILE, -(-width // TILE) * TILE
    t = t.reshape(B, hp // TILE, wp // TILE, TILE, TILE).permute(0, 1, 3, 2, 4).reshape(B, hp, wp)[:, :height, :width]
    return torch.where(t <= far, t, torch.zeros_like(t))


def render_depth(prims: Primitives, cam_pos: torch.Tensor, cam_quat: torch.Tensor, width: int, height: int,
                 fov: float, near: float, far: float, robot_link_poses: Optional[Mapping[str, torch.Tensor]] = None,
                 quantize: bool = True) -> torch.Tensor:
    """Depth [B, H, W] in metres as the world's head camera gives it: cast_depth truncated to whole
    millimetres as ManiSkill's int16 depth texture is (quantize=True), 0 where nothing is hit.
    cam_pos [B, 3] and cam_quat [B, 4] (w, x, y, z) are the camera's world pose (SAPIEN
    convention: x forward, y left, z up). robot_link_poses (Fetch link name -> world pose [B, 7])
    adds the box proxies of those links (tasks/kinematic/robot_proxies.py)."""
    if robot_link_poses is not None:
        prims = prims.cat(robot_primitives(robot_link_poses))
    depth = cast_depth(prims, cam_pos, cam_quat, width, height, fov, near, far)
    return depth_mm_to_m(depth_to_camera_mm(depth)) if quantize else depth


def depth_to_camera_mm(depth: torch.Tensor) -> torch.Tensor:
    """Depth in metres -> the int16 millimetres of ManiSkill's depth observation (truncated toward
    zero, as its `(position * 1000).to(torch.int16)`; exact up to 32.767 m, beyond the world's far)."""
    return (depth * 1000.0).to(torch.int16)
