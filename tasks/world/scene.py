"""Builders of one sub-scene's bodies from its layout (tasks/layout.py), all from primitives: the
static room and furniture, the fridge and cabinet articulations, objects and the goal marker; and
the layouts' per-sub-scene geometry as tensors. Each builder takes the ManiSkill scene and the
sub-scene index (set_scene_idxs), so the env merges the per-sub-scene results into batched views."""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
import sapien
import torch

from tasks.layout import (DRAWER_BOTTOM_Z, DRAWER_DEPTH, DRAWER_HANDLE_Z, DRAWER_OPEN_MAX, DRAWER_WALL_H,
                          FRIDGE_DOOR_T, FRIDGE_HANDLE_Z, FRIDGE_OPEN_MAX, FRIDGE_SHELF_Z, FRIDGE_WALL, Layout,
                          WALL_HEIGHT, WALL_THICK)


def quat_yaw(yaw: float) -> list:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def material(rgba) -> sapien.render.RenderMaterial:
    return sapien.render.RenderMaterial(base_color=list(rgba))


WALL_RGBA = (0.8, 0.78, 0.72, 1)


def static_boxes(lay: Layout) -> list:
    """The boxes of a layout's static actor (walls, furniture, the cabinet and fridge carcasses),
    each (centre [x, y, z] in the world, yaw or None for the axis-aligned walls, half sizes, rgba).
    build_static builds them; the kinematic twin (tasks/kinematic/) collides the arm with them."""
    W, D, T, H = lay.width, lay.depth, WALL_THICK, WALL_HEIGHT
    out = [([cx, cy, H / 2], None, [hx, hy, H / 2], WALL_RGBA)
           for cx, cy, hx, hy in ((0, D / 2 + T / 2, W / 2 + T, T / 2), (0, -D / 2 - T / 2, W / 2 + T, T / 2),
                                  (W / 2 + T / 2, 0, T / 2, D / 2), (-W / 2 - T / 2, 0, T / 2, D / 2))]

    def box(piece, center, half, rgba):
        c = piece.to_world(np.array(center, dtype=np.float64))
        out.append(([float(c[0]), float(c[1]), float(center[2])], piece.yaw, half, rgba))

    for kind, rgba in (("counter", (0.55, 0.45, 0.35, 1)), ("table", (0.45, 0.3, 0.2, 1)),
                       ("side_table", (0.35, 0.45, 0.55, 1)), ("bin", (0.3, 0.3, 0.3, 1)),
                       ("plant", (0.2, 0.5, 0.25, 1))):
        p = lay.pieces[kind]
        d, w, h = p.size
        box(p, [0, 0, h / 2], [d / 2, w / 2, h / 2], rgba)
    # cabinet carcass: plinth under the drawer, top plate, two sides, back
    p = lay.pieces["cabinet"]
    d, w, h = p.size
    col = (0.75, 0.75, 0.78, 1)
    z0 = DRAWER_BOTTOM_Z - 0.08
    box(p, [0, 0, z0 / 2], [d / 2, w / 2, z0 / 2], col)
    box(p, [0, 0, h - 0.02], [d / 2, w / 2, 0.02], col)
    box(p, [0, w / 2 - 0.02, (z0 + h) / 2], [d / 2, 0.02, (h - z0) / 2], col)
    box(p, [0, -w / 2 + 0.02, (z0 + h) / 2], [d / 2, 0.02, (h - z0) / 2], col)
    box(p, [-d / 2 + 0.02, 0, (z0 + h) / 2], [0.02, w / 2, (h - z0) / 2], col)
    # fridge carcass: back, sides, top, bottom, one shelf
    p = lay.pieces["fridge"]
    d, w, h = p.size
    t = FRIDGE_WALL
    col = (0.92, 0.92, 0.95, 1)
    box(p, [-d / 2 + t / 2, 0, h / 2], [t / 2, w / 2, h / 2], col)
    box(p, [0, w / 2 - t / 2, h / 2], [d / 2, t / 2, h / 2], col)
    box(p, [0, -w / 2 + t / 2, h / 2], [d / 2, t / 2, h / 2], col)
    box(p, [0, 0, h - t / 2], [d / 2, w / 2, t / 2], col)
    box(p, [0, 0, 0.1], [d / 2, w / 2, 0.1], col)
    box(p, [0, 0, FRIDGE_SHELF_Z - 0.015], [d / 2 - t, w / 2 - t, 0.015], (0.8, 0.85, 0.9, 1))
    return out


def build_static(scene, i: int, lay: Layout):
    """Walls, furniture, the cabinet and fridge carcasses of sub-scene i (static_boxes): one static actor."""
    b = scene.create_actor_builder()
    b.set_scene_idxs([i])
    b.initial_pose = sapien.Pose()  # shapes carry their own poses (room frame at the origin)
    wall_col = material(WALL_RGBA)
    for center, yaw, half, rgba in static_boxes(lay):
        pose = sapien.Pose(center) if yaw is None else sapien.Pose(center, quat_yaw(yaw))
        b.add_box_collision(pose, half)
        b.add_box_visual(pose, half, material=wall_col if yaw is None else material(rgba))
    return b.build_static(name=f"static_{i}")


def _articulation_root(scene, i: int, p):
    """Builder of a fixed articulation for layout piece p in sub-scene i, with its body link."""
    ab = scene.create_articulation_builder()
    ab.set_scene_idxs([i])
    ab.initial_pose = sapien.Pose([p.x, p.y, 0.0], quat_yaw(p.yaw))
    root = ab.create_link_builder()
    root.set_name("body")
    root.set_mass_and_inertia(10.0, sapien.Pose(), [1.0, 1.0, 1.0])
    return ab, root


def build_fridge(scene, i: int, lay: Layout):
    """The fridge of sub-scene i: a fixed body with a hinged door and its handle."""
    p = lay.pieces["fridge"]
    d, w, h = p.size
    s = p.hinge_side
    ab, root = _articulation_root(scene, i, p)
    door = ab.create_link_builder(root)
    door.set_name("door")
    T = FRIDGE_DOOR_T
    col = material((0.85, 0.88, 0.92, 1))
    panel = sapien.Pose([T / 2, -s * w / 2, h / 2 + 0.01])
    door.add_box_collision(panel, [T / 2, w / 2 - 0.005, h / 2 - 0.02], density=200)
    door.add_box_visual(panel, [T / 2, w / 2 - 0.005, h / 2 - 0.02], material=col)
    handle = sapien.Pose([T + 0.025, -s * (w - 0.07), FRIDGE_HANDLE_Z])
    door.add_box_collision(handle, [0.025, 0.015, 0.12], density=200)
    door.add_box_visual(handle, [0.025, 0.015, 0.12], material=material((0.2, 0.2, 0.2, 1)))
    # joint axis (joint frame x) = s * z: positive angles swing the door outwards
    q = [0.7071068, 0, -0.7071068, 0] if s > 0 else [0.7071068, 0, 0.7071068, 0]
    door.set_joint_name("door_hinge")
    door.set_joint_properties("revolute", limits=[[0.0, FRIDGE_OPEN_MAX]],
                              pose_in_parent=sapien.Pose([d / 2 + 0.003, s * w / 2, 0.0], q),
                              pose_in_child=sapien.Pose([0, 0, 0], q), friction=0.0, damping=0.0)
    return ab.build(name=f"fridge_{i}", fix_root_link=True)


def build_cabinet(scene, i: int, lay: Layout):
    """The cabinet of sub-scene i: a fixed body with a sliding drawer and its handle."""
    p = lay.pieces["cabinet"]
    d, w, h = p.size
    ab, root = _articulation_root(scene, i, p)
    dr = ab.create_link_builder(root)
    dr.set_name("drawer")
    col = material((0.65, 0.5, 0.35, 1))
    DD, zb, wh = DRAWER_DEPTH, DRAWER_BOTTOM_Z, DRAWER_WALL_H
    cx = d / 2 - DD / 2 - 0.02
    iw = w / 2 - 0.045
    parts = [([cx, 0, zb - 0.01], [DD / 2, iw, 0.01]),  # bottom
             ([cx - DD / 2 + 0.01, 0, zb + wh / 2], [0.01, iw, wh / 2]),  # back
             ([cx, iw - 0.01, zb + wh / 2], [DD / 2, 0.01, wh / 2]),
             ([cx, -iw + 0.01, zb + wh / 2], [DD / 2, 0.01, wh / 2]),
             ([d / 2 - 0.01, 0, zb + 0.05], [0.01, w / 2 - 0.046, 0.09])]  # front panel
    for c, half in parts:
        dr.add_box_collision(sapien.Pose(c), half, density=200)
        dr.add_box_visual(sapien.Pose(c), half, material=col)
    handle = sapien.Pose([d / 2 + 0.025, 0, DRAWER_HANDLE_Z])
    dr.add_box_collision(handle, [0.025, 0.1, 0.015], density=200)
    dr.add_box_visual(handle, [0.025, 0.1, 0.015], material=material((0.2, 0.2, 0.2, 1)))
    dr.set_joint_name("drawer_slide")
    dr.set_joint_properties("prismatic", limits=[[0.0, DRAWER_OPEN_MAX]], pose_in_parent=sapien.Pose(),
                            pose_in_child=sapien.Pose(), friction=0.0, damping=0.0)
    return ab.build(name=f"cabinet_{i}", fix_root_link=True)


def object_builder(scene, i: int, cat, initial_pose: sapien.Pose):
    """An actor builder of object category `cat` in sub-scene i (targets and distractors)."""
    b = scene.create_actor_builder()
    b.set_scene_idxs([i])
    mat = sapien.pysapien.physx.PhysxMaterial(0.8, 0.7, 0.0)
    if cat.shape == "box":
        b.add_box_collision(half_size=list(cat.dims), material=mat, density=cat.density)
        b.add_box_visual(half_size=list(cat.dims), material=material(cat.color))
    else:
        up = sapien.Pose(q=[0.7071068, 0, 0.7071068, 0])  # cylinder axis x -> z
        b.add_cylinder_collision(up, radius=cat.dims[0], half_length=cat.dims[1], material=mat, density=cat.density)
        b.add_cylinder_visual(up, radius=cat.dims[0], half_length=cat.dims[1], material=material(cat.color))
    b.initial_pose = initial_pose
    return b


def build_object(scene, i: int, cat):
    return object_builder(scene, i, cat, sapien.Pose([0, 0, 2.0 + i])).build(name=f"object_{i}")


def build_goal_marker(scene):
    """One visual-only actor over all sub-scenes (not a merge of per-scene actors: ManiSkill can
    hide only unmerged actors, and on GPU a hidden actor's set_pose is deferred until it is
    shown, so the sensors never see the marker)."""
    b = scene.create_actor_builder()
    b.add_sphere_visual(radius=0.04, material=material((0.1, 0.9, 0.1, 0.6)))
    b.initial_pose = sapien.Pose([0, 0, -1.0])
    return b.build_kinematic(name="goal_marker")


@dataclass(frozen=True)
class LayoutGeometry:
    """Per-sub-scene geometry of the built layouts as [B, ...] tensors (what the grasp, the
    enclosure test and the handle positions need every step)."""

    fridge_hinge: torch.Tensor  # [B, 3] hinge axis point at the handle height
    fridge_sign: torch.Tensor  # [B] hinge side (+1 / -1): the door angle's sign about z
    fridge_handle_bearing: torch.Tensor  # [B] bearing of the closed door's handle from the hinge
    fridge_handle_radius: torch.Tensor  # [B] handle distance from the hinge axis
    cabinet_axis: torch.Tensor  # [B, 3] the drawer's slide direction (out of the cabinet)
    drawer_handle_closed: torch.Tensor  # [B, 3] the closed drawer's handle
    fridge_box: torch.Tensor  # [B, 7] x, y, cos yaw, sin yaw, half depth, half width, height
    cabinet_box: torch.Tensor  # [B, 7] the same for the cabinet carcass

    @classmethod
    def of(cls, layouts, device) -> "LayoutGeometry":
        rows = {name: [] for name in (f.name for f in fields(cls))}
        for lay in layouts:
            for kind in ("fridge", "cabinet"):
                q = lay.pieces[kind]
                rows[f"{kind}_box"].append([q.x, q.y, math.cos(q.yaw), math.sin(q.yaw), q.size[0] / 2,
                                            q.size[1] / 2, q.size[2]])
            p = lay.pieces["fridge"]
            d, w, _ = p.size
            hinge = p.to_world(np.array([d / 2 + 0.003, p.hinge_side * w / 2]))
            handle = p.to_world(np.array([d / 2 + 0.003 + FRIDGE_DOOR_T + 0.025,
                                          p.hinge_side * w / 2 - p.hinge_side * (w - 0.07)]))
            rows["fridge_hinge"].append([hinge[0], hinge[1], FRIDGE_HANDLE_Z])
            rows["fridge_sign"].append(float(p.hinge_side))
            rows["fridge_handle_bearing"].append(math.atan2(handle[1] - hinge[1], handle[0] - hinge[0]))
            rows["fridge_handle_radius"].append(float(np.hypot(handle[1] - hinge[1], handle[0] - hinge[0])))
            c = lay.pieces["cabinet"]
            rows["cabinet_axis"].append([math.cos(c.yaw), math.sin(c.yaw), 0.0])
            closed = c.to_world(np.array([c.size[0] / 2 + 0.025, 0.0]))
            rows["drawer_handle_closed"].append([closed[0], closed[1], DRAWER_HANDLE_Z])
        return cls(**{k: torch.tensor(v, dtype=torch.float32, device=device) for k, v in rows.items()})
