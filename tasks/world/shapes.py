"""The box shapes of one sub-scene's bodies, as plain numbers (no SAPIEN): the static room and
furniture in the room frame, the fridge door in its link frame, the cabinet drawer in its link
frame, and the two joints' frames. scene.py builds the SAPIEN bodies from these lists and
tasks/kinematic/primitives.py ray-casts the same lists, so the two cannot drift apart."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tasks.layout import (DRAWER_BOTTOM_Z, DRAWER_DEPTH, DRAWER_HANDLE_Z, DRAWER_WALL_H, FRIDGE_DOOR_T,
                          FRIDGE_HANDLE_Z, FRIDGE_SHELF_Z, FRIDGE_WALL, Layout, WALL_HEIGHT, WALL_THICK)

IDENTITY_Q = (1.0, 0.0, 0.0, 0.0)
# density (kg/m^3) of the door's and the drawer's shapes
MOVING_PART_DENSITY = 200


@dataclass(frozen=True)
class BoxPart:
    """One box shape (collision and visual alike) in its body's frame."""

    center: tuple  # (x, y, z)
    quat: tuple  # (w, x, y, z)
    half: tuple  # half sizes along the box's own axes
    rgba: tuple


def quat_yaw(yaw: float) -> list:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


WALL_RGBA = (0.8, 0.78, 0.72, 1)
FURNITURE_RGBA = (("counter", (0.55, 0.45, 0.35, 1)), ("table", (0.45, 0.3, 0.2, 1)),
                  ("side_table", (0.35, 0.45, 0.55, 1)), ("bin", (0.3, 0.3, 0.3, 1)), ("plant", (0.2, 0.5, 0.25, 1)))
CABINET_RGBA = (0.75, 0.75, 0.78, 1)
FRIDGE_RGBA = (0.92, 0.92, 0.95, 1)
SHELF_RGBA = (0.8, 0.85, 0.9, 1)
DOOR_RGBA = (0.85, 0.88, 0.92, 1)
DRAWER_RGBA = (0.65, 0.5, 0.35, 1)
HANDLE_RGBA = (0.2, 0.2, 0.2, 1)


def static_parts(lay: Layout) -> list:
    """Walls, furniture, the cabinet and fridge carcasses of a layout, in the room (world) frame."""
    W, D, T, H = lay.width, lay.depth, WALL_THICK, WALL_HEIGHT
    parts = []
    for cx, cy, hx, hy in ((0, D / 2 + T / 2, W / 2 + T, T / 2), (0, -D / 2 - T / 2, W / 2 + T, T / 2),
                           (W / 2 + T / 2, 0, T / 2, D / 2), (-W / 2 - T / 2, 0, T / 2, D / 2)):
        parts.append(BoxPart((cx, cy, H / 2), IDENTITY_Q, (hx, hy, H / 2), WALL_RGBA))

    def box(piece, center, half, rgba):
        c = piece.to_world(np.array(center, dtype=np.float64))
        parts.append(BoxPart((float(c[0]), float(c[1]), float(center[2])), tuple(quat_yaw(piece.yaw)), tuple(half),
                             rgba))

    for kind, rgba in FURNITURE_RGBA:
        p = lay.pieces[kind]
        d, w, h = p.size
        box(p, [0, 0, h / 2], [d / 2, w / 2, h / 2], rgba)
    # cabinet carcass: plinth under the drawer, top plate, two sides, back
    p = lay.pieces["cabinet"]
    d, w, h = p.size
    z0 = DRAWER_BOTTOM_Z - 0.08
    box(p, [0, 0, z0 / 2], [d / 2, w / 2, z0 / 2], CABINET_RGBA)
    box(p, [0, 0, h - 0.02], [d / 2, w / 2, 0.02], CABINET_RGBA)
    box(p, [0, w / 2 - 0.02, (z0 + h) / 2], [d / 2, 0.02, (h - z0) / 2], CABINET_RGBA)
    box(p, [0, -w / 2 + 0.02, (z0 + h) / 2], [d / 2, 0.02, (h - z0) / 2], CABINET_RGBA)
    box(p, [-d / 2 + 0.02, 0, (z0 + h) / 2], [0.02, w / 2, (h - z0) / 2], CABINET_RGBA)
    # fridge carcass: back, sides, top, bottom, one shelf
    p = lay.pieces["fridge"]
    d, w, h = p.size
    t = FRIDGE_WALL
    box(p, [-d / 2 + t / 2, 0, h / 2], [t / 2, w / 2, h / 2], FRIDGE_RGBA)
    box(p, [0, w / 2 - t / 2, h / 2], [d / 2, t / 2, h / 2], FRIDGE_RGBA)
    box(p, [0, -w / 2 + t / 2, h / 2], [d / 2, t / 2, h / 2], FRIDGE_RGBA)
    box(p, [0, 0, h - t / 2], [d / 2, w / 2, t / 2], FRIDGE_RGBA)
    box(p, [0, 0, 0.1], [d / 2, w / 2, 0.1], FRIDGE_RGBA)
    box(p, [0, 0, FRIDGE_SHELF_Z - 0.015], [d / 2 - t, w / 2 - t, 0.015], SHELF_RGBA)
    return parts


def articulation_root(lay: Layout, kind: str) -> tuple:
    """(position, quaternion) of the fridge's / cabinet's fixed root link in the room frame."""
    p = lay.pieces[kind]
    return (p.x, p.y, 0.0), tuple(quat_yaw(p.yaw))


def door_joint(lay: Layout) -> tuple:
    """The door hinge's frame in the fridge's root frame: (position, quaternion). The joint axis
    (the frame's x) is hinge_side * z, so positive angles swing the door outwards."""
    p = lay.pieces["fridge"]
    d, w, _ = p.size
    s = p.hinge_side
    q = (0.7071068, 0, -0.7071068, 0) if s > 0 else (0.7071068, 0, 0.7071068, 0)
    return (d / 2 + 0.003, s * w / 2, 0.0), q


def door_parts(lay: Layout) -> list:
    """The door panel and its handle in the door link's frame (the hinge point, axes of the root)."""
    p = lay.pieces["fridge"]
    _, w, h = p.size
    s = p.hinge_side
    T = FRIDGE_DOOR_T
    return [BoxPart((T / 2, -s * w / 2, h / 2 + 0.01), IDENTITY_Q, (T / 2, w / 2 - 0.005, h / 2 - 0.02), DOOR_RGBA),
            BoxPart((T + 0.025, -s * (w - 0.07), FRIDGE_HANDLE_Z), IDENTITY_Q, (0.025, 0.015, 0.12), HANDLE_RGBA)]


def drawer_parts(lay: Layout) -> list:
    """The drawer's bottom, back, sides, front panel and handle in the drawer link's frame (the
    cabinet's root frame when the drawer is closed; it slides along its x)."""
    p = lay.pieces["cabinet"]
    d, w, _ = p.size
    DD, zb, wh = DRAWER_DEPTH, DRAWER_BOTTOM_Z, DRAWER_WALL_H
    cx = d / 2 - DD / 2 - 0.02
    iw = w / 2 - 0.045
    boxes = [([cx, 0, zb - 0.01], [DD / 2, iw, 0.01]),  # bottom
             ([cx - DD / 2 + 0.01, 0, zb + wh / 2], [0.01, iw, wh / 2]),  # back
             ([cx, iw - 0.01, zb + wh / 2], [DD / 2, 0.01, wh / 2]),
             ([cx, -iw + 0.01, zb + wh / 2], [DD / 2, 0.01, wh / 2]),
             ([d / 2 - 0.01, 0, zb + 0.05], [0.01, w / 2 - 0.046, 0.09])]  # front panel
    parts = [BoxPart(tuple(c), IDENTITY_Q, tuple(half), DRAWER_RGBA) for c, half in boxes]
    parts.append(BoxPart((d / 2 + 0.025, 0, DRAWER_HANDLE_Z), IDENTITY_Q, (0.025, 0.1, 0.015), HANDLE_RGBA))
    return parts
