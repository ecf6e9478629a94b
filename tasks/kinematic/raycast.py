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

Everything is batched over the B cameras and the H * W pixels; the only Python loop runs over
chunks of primitives, to bound memory.
"""
from __future__ import annotations

import math

import torch

from typing import Mapping, Optional

from tasks.kinematic.primitives import Primitives, quat_to_matrix
from tasks.kinematic.robot_proxies import robot_primitives

# elements of the [B, chunk, pixels] working tensors per chunk of primitives
_CHUNK_ELEMENTS = 1 << 21
_EPS = 1e-12


def camera_rays(width: int, height: int, fov: float, device="cpu") -> torch.Tensor:
    """Ray directions [H, W, 3] in the camera frame (x forward, y left, z up), scaled so their
    forward component is 1: a hit at ray parameter t lies at depth t."""
    if width < 1 or height < 1:
        raise ValueError(f"image size must be positive, got {width} x {height}")
    if not 0.0 < fov < math.pi:
        raise ValueError(f"fov must lie in (0, pi) rad, got {fov}")
    f = (height / 2) / math.tan(fov / 2)
    u = (torch.arange(width, dtype=torch.float32, device=device) + 0.5 - width / 2) / f
    v = (torch.arange(height, dtype=torch.float32, device=device) + 0.5 - height / 2) / f
    vv, uu = torch.meshgrid(v, u, indexing="ij")
    return torch.stack([torch.ones_like(uu), -uu, -vv], -1)


def _visible(cam_pos, cam_rot, center, radius, valid, near: float, far: float, tan_x: float, tan_y: float):
    """[B, N] mask of the primitives whose bounding spheres (centre [B, N, 3], radius [B, N]) reach
    into the camera's view frustum (a conservative cull: what it drops cannot be hit)."""
    c = (cam_rot.transpose(-1, -2)[:, None] @ (center - cam_pos[:, None])[..., None])[..., 0]  # camera frame
    x, y, z = c.unbind(-1)
    return valid & (x + radius >= near) & (x - radius <= far) & \
        (y.abs() - tan_x * x <= radius * math.sqrt(1 + tan_x ** 2)) & \
        (z.abs() - tan_y * x <= radius * math.sqrt(1 + tan_y ** 2))


def _local_rays(cam_pos, cam_rot, rays, bi, center, rot) -> tuple:
    """For K (sub-scene, primitive) pairs: ray origins [K, 3, 1] and directions [K, 3, P] in the
    primitive's frame (rays [3, P] in the camera frame)."""
    rt = rot.transpose(-1, -2)  # local from world
    ol = rt @ (cam_pos[bi] - center)[..., None]
    return ol, (rt @ cam_rot[bi]) @ rays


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


def _nearest(best, cam_pos, cam_rot, rays, mask, center, rot, hit, near: float, *shape) -> None:
    """Lower best [B, P] to the nearest hit of the primitives where mask [B, N] holds, in chunks of
    (sub-scene, primitive) pairs."""
    bi, ni = mask.nonzero(as_tuple=True)
    step = max(1, _CHUNK_ELEMENTS // (3 * rays.shape[1]))
    for s in range(0, len(bi), step):
        b, n = bi[s:s + step], ni[s:s + step]
        ol, dl = _local_rays(cam_pos, cam_rot, rays, b, center[b, n], rot[b, n])
        t = hit(ol, dl, *(x[b, n] for x in shape), near)
        best.scatter_reduce_(0, b[:, None].expand_as(t), t, "amin")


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
    rays = camera_rays(width, height, fov, cam_pos.device).reshape(-1, 3).T.contiguous()  # [3, P]
    cam_rot = quat_to_matrix(cam_quat)
    tan_y = math.tan(fov / 2)  # the frustum's half-angle tangents (pixel edges, square pixels)
    tan_x = tan_y * width / height
    t = torch.full((B, rays.shape[1]), math.inf, device=cam_pos.device)
    box_r = prims.box_half.norm(dim=-1)
    mask = _visible(cam_pos, cam_rot, prims.box_center, box_r, prims.box_valid, near, far, tan_x, tan_y)
    _nearest(t, cam_pos, cam_rot, rays, mask, prims.box_center, prims.box_rot, _hit_boxes, near, prims.box_half)
    if prims.cyl_center.shape[1]:
        cyl_r = torch.hypot(prims.cyl_radius, prims.cyl_half_len)
        mask = _visible(cam_pos, cam_rot, prims.cyl_center, cyl_r, prims.cyl_valid, near, far, tan_x, tan_y)
        _nearest(t, cam_pos, cam_rot, rays, mask, prims.cyl_center, prims.cyl_rot, _hit_cylinders, near,
                 prims.cyl_radius, prims.cyl_half_len)
    t = torch.where(t <= far, t, torch.zeros_like(t))
    return t.reshape(B, height, width)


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
    return depth_to_camera_mm(depth).float() / 1000.0 if quantize else depth


def depth_to_camera_mm(depth: torch.Tensor) -> torch.Tensor:
    """Depth in metres -> the int16 millimetres of ManiSkill's depth observation (truncated toward
    zero, as its `(position * 1000).to(torch.int16)`)."""
    return (depth * 1000.0).to(torch.int16)
