"""Builders of one sub-scene's bodies from its layout (tasks/layout.py), all from primitives (the
box shapes of tasks/world/shapes.py): the static room and furniture, the fridge and cabinet
articulations, objects and the goal marker; and the layouts' per-sub-scene geometry as tensors.
Each builder takes the ManiSkill scene and the sub-scene index (set_scene_idxs), so the env merges
the per-sub-scene results into batched views."""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
import sapien
import torch

from tasks.layout import DRAWER_HANDLE_Z, DRAWER_OPEN_MAX, FRIDGE_DOOR_T, FRIDGE_HANDLE_Z, FRIDGE_OPEN_MAX, Layout
from tasks.world.shapes import (MOVING_PART_DENSITY, BoxPart, articulation_root, door_joint, door_parts, drawer_parts,
                                static_parts)


def material(rgba) -> sapien.render.RenderMaterial:
    return sapien.render.RenderMaterial(base_color=list(rgba))


def _pose(part: BoxPart) -> sapien.Pose:
    return sapien.Pose(list(part.center), list(part.quat))


def build_static(scene, i: int, lay: Layout):
    """Walls, furniture, the cabinet and fridge carcasses of sub-scene i (shapes.static_parts):
    one static actor."""
    b = scene.create_actor_builder()
    b.set_scene_idxs([i])
    b.initial_pose = sapien.Pose()  # shapes carry their own poses (room frame at the origin)
    for part in static_parts(lay):
        b.add_box_collision(_pose(part), list(part.half))
        b.add_box_visual(_pose(part), list(part.half), material=material(part.rgba))
    return b.build_static(name=f"static_{i}")


def _articulation_root(scene, i: int, lay: Layout, kind: str):
    """Builder of a fixed articulation for layout piece `kind` in sub-scene i, with its body link."""
    ab = scene.create_articulation_builder()
    ab.set_scene_idxs([i])
    p, q = articulation_root(lay, kind)
    ab.initial_pose = sapien.Pose(list(p), list(q))
    root = ab.create_link_builder()
    root.set_name("body")
    root.set_mass_and_inertia(10.0, sapien.Pose(), [1.0, 1.0, 1.0])
    return ab, root


def _add_parts(link, parts) -> None:
    for part in parts:
        link.add_box_collision(_pose(part), list(part.half), density=MOVING_PART_DENSITY)
        link.add_box_visual(_pose(part), list(part.half), material=material(part.rgba))


def build_fridge(scene, i: int, lay: Layout):
    """The fridge of sub-scene i: a fixed body with a hinged door and its handle (shapes.door_parts)."""
    ab, root = _articulation_root(scene, i, lay, "fridge")
    door = ab.create_link_builder(root)
    door.set_name("door")
    _add_parts(door, door_parts(lay))
    p, q = door_joint(lay)
    door.set_joint_name("door_hinge")
    door.set_joint_properties("revolute", limits=[[0.0, FRIDGE_OPEN_MAX]], pose_in_parent=sapien.Pose(list(p), list(q)),
                              pose_in_child=sapien.Pose([0, 0, 0], list(q)), friction=0.0, damping=0.0)
    return ab.build(name=f"fridge_{i}", fix_root_link=True)


def build_cabinet(scene, i: int, lay: Layout):
    """The cabinet of sub-scene i: a fixed body with a sliding drawer and its handle (shapes.drawer_parts)."""
    ab, root = _articulation_root(scene, i, lay, "cabinet")
    dr = ab.create_link_builder(root)
    dr.set_name("drawer")
    _add_parts(dr, drawer_parts(lay))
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
