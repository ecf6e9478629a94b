"""The kinematic twin's ray-cast depth (tasks/kinematic/): hand-computed images of single
primitives, then the world's scenes against SAPIEN's rendered head-camera depth."""
from __future__ import annotations

import math

import gymnasium as gym
import pytest
import torch

from tasks.kinematic.primitives import (GROUND_HALF, Primitives, SceneGeometry, boxes_only, cylinders_only,
                                        quat_to_matrix)
from tasks.kinematic.raycast import camera_rays, cast_depth, depth_to_camera_mm, render_depth
from tasks.kinematic.robot_proxies import DEFAULT_SLICES, _slabs, fetch_link_proxies, robot_primitives
from tasks.layout import approach_pose, make_layout
from tasks.objects import CATEGORIES
from tasks.observations import depth_mm_to_m
from tasks.world import shapes

# a 5 x 5 camera with a 90 degree field of view: f = 2.5 px, so the pixel centres' rays have
# offsets (u + 0.5 - 2.5) / 2.5 = -0.8, -0.4, 0, 0.4, 0.8 (left-right, up-down) at unit depth
S, FOV = 5, math.pi / 2
ID_Q = (1.0, 0.0, 0.0, 0.0)


def _rot(q) -> torch.Tensor:
    return quat_to_matrix(torch.tensor([q], dtype=torch.float32))


def box(center, half, q=ID_Q) -> Primitives:
    return boxes_only(torch.tensor([[center]], dtype=torch.float32), _rot(q)[None],
                      torch.tensor([[half]], dtype=torch.float32), torch.ones(1, 1, dtype=torch.bool))


def cylinder(center, radius, half_len, q=ID_Q) -> Primitives:
    return cylinders_only(torch.tensor([[center]], dtype=torch.float32), _rot(q)[None], torch.tensor([[radius]]),
                          torch.tensor([[half_len]]), torch.ones(1, 1, dtype=torch.bool))


def cast(prims, pos=(0.0, 0.0, 0.0), q=ID_Q, near=0.01, far=10.0, size=S, fov=FOV) -> torch.Tensor:
    B = prims.batch_size
    return cast_depth(prims, torch.tensor([pos] * B), torch.tensor([q] * B), size, size, fov, near, far)


def about_y(angle: float) -> tuple:  # positive angles turn the forward axis (x) down
    return (math.cos(angle / 2), 0.0, math.sin(angle / 2), 0.0)


def test_the_rays_follow_sapiens_pinhole_intrinsics():
    """fov is vertical, fx = fy = (H / 2) / tan(fov / 2), pixel centres, v down, u to the right
    (SAPIEN's camera: x forward, y left, z up); the forward component is 1 (z-depth)."""
    r = camera_rays(S, S, FOV)
    assert r.shape == (S, S, 3) and torch.all(r[..., 0] == 1)
    assert torch.allclose(r[0, 0], torch.tensor([1.0, 0.8, 0.8]))  # top-left pixel: left and up
    assert torch.allclose(r[4, 3], torch.tensor([1.0, -0.4, -0.8]))
    wide = camera_rays(64, 32, 1.6)
    f = 16 / math.tan(0.8)
    assert torch.allclose(wide[0, 0, 1:], torch.tensor([(32 - 0.5) / f, (16 - 0.5) / f]))


def test_a_box_face_reads_its_depth_along_the_axis_not_the_ray_length():
    d = cast(box((2.0, 0.0, 0.0), (0.5, 1.5, 1.5)))
    # every pixel's ray meets the front face x = 1.5 (offsets up to 0.8 * 1.5 = 1.2 < 1.5)
    assert torch.allclose(d, torch.full((1, S, S), 1.5))


def test_a_box_side_face_at_the_edge_of_the_image():
    # the box spans x in [1, 3], y in [1, 2]: the ray y = 0.8 x enters through the face y = 1 at
    # x = 1.25, the ray y = 0.4 x at x = 2.5, the centre column misses it
    d = cast(box((2.0, 1.5, 0.0), (1.0, 0.5, 5.0)))[0]
    assert torch.allclose(d[:, 0], torch.full((S,), 1.25))
    assert torch.allclose(d[:, 1], torch.full((S,), 2.5))
    assert torch.all(d[:, 2:] == 0)


def test_an_upright_cylinder_centre_and_edge():
    r = 0.8
    d = cast(cylinder((2.0, 0.0, 0.0), r, 5.0))[0]
    assert d[2, 2].item() == pytest.approx(2.0 - r, abs=1e-5)
    # the ray (1, 0.4): (t - 2)^2 + (0.4 t)^2 = r^2, nearer root
    a, b, c = 1 + 0.4 ** 2, -4.0, 4.0 - r * r
    t = (-b - math.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert d[2, 1].item() == pytest.approx(t, abs=1e-5) and d[2, 3].item() == pytest.approx(t, abs=1e-5)
    assert d[2, 0].item() == 0  # (1 + 0.64) t^2 - 4 t + 3.36 = 0 has no root: the ray passes by


def test_a_camera_looking_down_sees_a_cylinder_cap_and_the_ground():
    down = about_y(math.pi / 2)
    d = cast(cylinder((0.0, 0.0, 0.0), 0.5, 1.0), pos=(0.0, 0.0, 3.0), q=down)[0]
    assert d[2, 2].item() == pytest.approx(2.0, abs=1e-5)  # top cap at z = 1
    # tilted down by 30 degrees at height 1 over the ground's top face (z = 0)
    ground = box((0.0, 0.0, -GROUND_HALF[2]), GROUND_HALF)
    d = cast(ground, pos=(0.0, 0.0, 1.0), q=about_y(math.radians(30)))[0]
    assert d[2, 2].item() == pytest.approx(2.0, abs=1e-5)  # the axis meets the floor after 1 / sin 30
    # bottom row (0.8 down): the ray's z drop per unit depth is sin 30 + 0.8 cos 30
    drop = math.sin(math.radians(30)) + 0.8 * math.cos(math.radians(30))
    assert d[4, 2].item() == pytest.approx(1.0 / drop, abs=1e-5)
    assert torch.all(d[0] == 0)  # the top row looks above the horizon: no hit


def test_nothing_in_view_near_and_far_read_zero():
    assert torch.all(cast(box((-3.0, 0.0, 0.0), (0.5, 0.5, 0.5))) == 0)  # behind the camera
    assert torch.all(cast(box((12.0, 0.0, 0.0), (0.5, 5.0, 5.0))) == 0)  # beyond far = 10
    assert torch.all(cast(box((0.05, 0.0, 0.0), (0.04, 5.0, 5.0)), near=0.2) == 0)  # nearer than near
    # the camera inside a box does not see its inside
    assert torch.all(cast(box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))) == 0)


def test_a_rotated_camera_sees_the_rotated_scene_alike():
    """Turning the camera and every primitive by one rotation about the camera leaves the image."""
    scene = [((2.0, 0.3, 0.2), (0.5, 0.7, 0.6), (0.9, 0.1, 0.3, 0.2)), ((3.0, -1.0, 0.0), (0.3, 0.6, 1.5), ID_Q)]
    q = torch.tensor([0.8, 0.2, -0.3, 0.4])
    q = q / q.norm()
    R = quat_to_matrix(q)

    def qmul(a, b):
        w1, x1, y1, z1 = a.unbind(-1)
        w2, x2, y2, z2 = b.unbind(-1)
        return torch.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], -1)

    def prims(turn: bool) -> Primitives:
        c = torch.tensor([[s[0] for s in scene]])
        qs = torch.tensor([[s[2] for s in scene]])
        if turn:
            c = (R @ c[0].T).T[None]
            qs = qmul(q.expand(2, 4), qs[0])[None]
        return boxes_only(c, quat_to_matrix(qs), torch.tensor([[s[1] for s in scene]]),
                          torch.ones(1, 2, dtype=torch.bool))

    a = cast(prims(False), size=9)
    b = cast(prims(True), q=tuple(q.tolist()), size=9)
    assert (a > 0).sum() > 20
    assert torch.allclose(a, b, atol=1e-4)


def test_batch_entries_are_independent_and_padding_is_ignored():
    """Two sub-scenes cast together give what each gives alone; an invalid (padding) box that
    would block the view is ignored."""
    centers = torch.tensor([[[2.0, 0.0, 0.0], [0.5, 0.0, 0.0]], [[3.0, 0.5, 0.0], [4.0, 0.0, 0.0]]])
    halves = torch.tensor([[[0.5, 0.3, 0.3], [0.1, 5.0, 5.0]], [[0.2, 0.2, 0.2], [0.2, 5.0, 5.0]]])
    rot = torch.eye(3).expand(2, 2, 3, 3)
    valid = torch.tensor([[True, False], [True, True]])
    pos = torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.2, 0.1]])
    q = torch.tensor([[1.0, 0, 0, 0], list(about_y(0.1))])
    both = cast_depth(boxes_only(centers, rot, halves, valid), pos, q, 7, 7, FOV, 0.01, 10.0)
    for b in range(2):
        keep = valid[b]
        alone = cast_depth(boxes_only(centers[b:b + 1, keep], rot[b:b + 1, keep], halves[b:b + 1, keep],
                                      valid[b:b + 1, keep]), pos[b:b + 1], q[b:b + 1], 7, 7, FOV, 0.01, 10.0)
        assert torch.equal(both[b], alone[0])
    assert both[0, 3, 3].item() == pytest.approx(1.5)  # the padding box at x = 0.5 is not seen
    assert not torch.equal(both[0], both[1])


def test_render_depth_truncates_to_millimetres_like_the_camera():
    """ManiSkill's depth is (position z * 1000).to(int16): millimetres truncated toward zero."""
    p = box((1.2349, 0.0, 0.0), (0.0001, 5.0, 5.0))  # front face at 1.2348 m
    exact = cast(p)
    q = render_depth(p, torch.zeros(1, 3), torch.tensor([ID_Q]), S, S, FOV, 0.01, 10.0)
    assert exact[0, 2, 2].item() == pytest.approx(1.2348, abs=1e-5)
    assert torch.all(q == 1.234)
    assert torch.equal(depth_to_camera_mm(torch.tensor([1.2348, 0.0, 2.0009])), torch.tensor([1234, 0, 2000],
                                                                                             dtype=torch.int16))


def test_bad_input_raises_one_clear_error():
    p = box((2.0, 0.0, 0.0), (0.5, 0.5, 0.5))
    with pytest.raises(ValueError, match=r"cam_pos / cam_quat must be \[1, 3\] / \[1, 4\]"):
        cast_depth(p, torch.zeros(2, 3), torch.tensor([ID_Q]), S, S, FOV, 0.01, 10.0)
    with pytest.raises(ValueError, match="0 < near < far"):
        cast(p, near=1.0, far=0.5)
    with pytest.raises(ValueError, match="fov must lie in"):
        cast(p, fov=4.0)
    g = SceneGeometry.of([make_layout(0)])
    with pytest.raises(ValueError, match=r"obj_category must lie in \[0, 20\)"):
        g.primitives(torch.zeros(1), torch.zeros(1), torch.tensor([[0, 0, 1, 1, 0, 0, 0.0]]), torch.tensor([20]))
    with pytest.raises(ValueError, match=r"door_angle has shape \(2,\), expected \(1,\)"):
        g.primitives(torch.zeros(2), torch.zeros(1), torch.tensor([[0, 0, 1, 1, 0, 0, 0.0]]), torch.tensor([0]))
    with pytest.raises(ValueError, match=r"no proxy for link\(s\) \['head_tilt_link'\]"):
        robot_primitives({"head_tilt_link": torch.zeros(1, 7)})


def test_scene_geometry_holds_every_shape_of_the_built_bodies():
    """Per sub-scene: the static parts (scene.py's static actor) and the ground, the door's and the
    drawer's parts, and one object slot that is a box or a cylinder as its category says."""
    lays = [make_layout(s) for s in (0, 1, 2)]
    g = SceneGeometry.of(lays)
    cats = torch.tensor([0, 10, 3])  # red_cube (box), red_can (cylinder), yellow_brick (box)
    pose = torch.tensor([[1.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0]] * 3)
    p = g.primitives(torch.zeros(3), torch.zeros(3), pose, cats)
    n_static = len(shapes.static_parts(lays[0])) + 1
    n_moving = len(shapes.door_parts(lays[0])) + len(shapes.drawer_parts(lays[0]))
    assert p.box_center.shape == (3, n_static + n_moving + 1, 3) and p.cyl_center.shape == (3, 1, 3)
    assert p.box_valid[:, -1].tolist() == [True, False, True] and p.cyl_valid[:, 0].tolist() == [False, True, False]
    assert torch.allclose(p.box_half[0, -1], torch.tensor(CATEGORIES[0].dims))
    assert p.cyl_radius[1, 0].item() == pytest.approx(CATEGORIES[10].dims[0])
    assert p.cyl_half_len[1, 0].item() == pytest.approx(CATEGORIES[10].dims[1])
    # the static parts sit where shapes.static_parts puts them, in the room frame
    first = shapes.static_parts(lays[1])[5]
    assert torch.allclose(p.box_center[1, 5], torch.tensor(first.center, dtype=torch.float32))
    # the drawer slides along the cabinet's front axis
    p2 = g.primitives(torch.zeros(3), torch.full((3,), 0.3), pose, cats)
    k = slice(n_static + len(shapes.door_parts(lays[0])), n_static + n_moving)
    yaw = torch.tensor([lay.pieces["cabinet"].yaw for lay in lays])
    shift = torch.stack([torch.cos(yaw), torch.sin(yaw), torch.zeros(3)], 1) * 0.3
    assert torch.allclose(p2.box_center[:, k] - p.box_center[:, k], shift[:, None].expand(3, k.stop - k.start, 3),
                          atol=1e-5)


def test_several_objects_per_sub_scene():
    """[B, K] objects (the Category Pick distractors): each a box or a cylinder slot by category."""
    g = SceneGeometry.of([make_layout(0), make_layout(1)])
    pose = torch.tensor([[[1.0, 0.0, 0.5, 1, 0, 0, 0], [2.0, 0.0, 0.5, 1, 0, 0, 0], [3.0, 0.0, 0.5, 1, 0, 0, 0]]] * 2)
    cats = torch.tensor([[0, 10, 11], [12, 1, 2]])
    p = g.primitives(torch.zeros(2), torch.zeros(2), pose, cats)
    assert p.cyl_center.shape == (2, 3, 3)
    assert p.cyl_valid.tolist() == [[False, True, True], [True, False, False]]
    assert p.box_valid[:, -3:].tolist() == [[True, False, False], [False, True, True]]
    assert torch.equal(p.cyl_center[0, 1], pose[0, 1, :3])
    with pytest.raises(ValueError, match=r"obj_category has shape \(2, 2\), expected \(2, 3\)"):
        g.primitives(torch.zeros(2), torch.zeros(2), pose, cats[:, :2])


def test_robot_proxies_cover_the_fetch_links_but_the_head():
    proxies = fetch_link_proxies()
    assert {"gripper_link", "wrist_roll_link", "forearm_roll_link", "base_link"} <= set(proxies)
    assert not {"head_pan_link", "head_tilt_link"} & set(proxies)
    g = proxies["gripper_link"]
    assert g.box_center.shape == g.box_half.shape and len(g.box_center) + len(g.cyl_center) == DEFAULT_SLICES
    assert (g.box_half > 0).all()
    pose = torch.tensor([[1.0, 2.0, 0.5, 1.0, 0.0, 0.0, 0.0]])
    p = robot_primitives({"gripper_link": pose})
    assert torch.allclose(p.box_center[0], torch.tensor(g.box_center, dtype=torch.float32) + pose[0, :3], atol=1e-6)


def test_a_slab_is_bounded_by_a_box_or_a_cylinder_whichever_is_tighter():
    g = torch.Generator().manual_seed(0)
    angle = torch.rand(4000, generator=g) * 2 * math.pi
    rod = torch.stack([torch.rand(4000, generator=g) * 0.4, 0.05 * torch.cos(angle), 0.05 * torch.sin(angle)], 1)
    p = _slabs(rod.double().numpy(), 2)  # a round rod along x: two cylinders of radius 0.05 along x
    assert len(p.box_center) == 0 and len(p.cyl_center) == 2
    assert p.cyl_radius == pytest.approx([0.05, 0.05], abs=1e-6)
    assert p.cyl_half_len == pytest.approx([0.1, 0.1], abs=1e-3)
    assert p.cyl_rot[0] @ [0.0, 0.0, 1.0] == pytest.approx([1.0, 0.0, 0.0])  # the cylinders' axis is x
    slab = torch.rand(4000, 3, generator=g) * torch.tensor([0.1, 0.4, 0.2])  # a box, longest along y
    p = _slabs(slab.double().numpy(), 3)
    assert len(p.cyl_center) == 0 and len(p.box_center) == 3
    assert p.box_half[:, 1] == pytest.approx([0.4 / 6] * 3, abs=1e-3)


# ---------------------------------------------------------------------------------------------
# against SAPIEN's render of the world

HEAD = dict(width=64, height=64, fov=1.6, near=0.01, far=10.0)  # tasks/world/robot.py's fetch_head
AGREEMENT = 0.95  # share of pixels within TOLERANCE of SAPIEN's depth
TOLERANCE = 0.02
# The arm rests tucked, out of the head camera's view, as these cases were measured; the forward
# arm fills half the view at rest (tests/tasks/test_kinematic_depth.py measures the twin with it).
REST_POSE = "tucked"


def twin_depth(u) -> torch.Tensor:
    """The ray-cast head depth of sub-scene 0's current state, read from the SAPIEN env."""
    g = SceneGeometry.of(u.layouts)
    prims = g.primitives(u.fridge.get_qpos()[:, 0], u.cabinet.get_qpos()[:, 0], u.obj.pose.raw_pose,
                         torch.tensor(u.categories))
    cam = u._sensors["fetch_head"].camera.global_pose.raw_pose
    links = {n: u.agent.robot.links_map[n].pose.raw_pose for n in fetch_link_proxies()}
    return render_depth(prims, cam[:, :3], cam[:, 3:], robot_link_poses=links, **HEAD)


def agreement(u, raw=None, exact: bool = False) -> float:
    """Share of pixels within TOLERANCE of SAPIEN's depth (exact: equal to the millimetre)."""
    raw = u._get_obs_sensor_data() if raw is None else raw
    sapien_depth = depth_mm_to_m(raw["fetch_head"]["depth"][..., 0])
    err = (twin_depth(u) - sapien_depth).abs()
    return (err == 0 if exact else err <= TOLERANCE).float().mean().item()


@pytest.fixture(scope="module")
def depth_env():
    e = gym.make("FetchPick-v0", num_envs=1, obs_mode="depth", camera_size=64, split="eval", force_threshold=None,
                 rest_pose=REST_POSE)
    yield e
    e.close()


def _episode_of_shape(u, shape: str, skip: int = 0):
    eps = [ep for ep in u.episode_list(0) if CATEGORIES[int(ep["category"])].shape == shape]
    return eps[skip]


@pytest.mark.slow
@pytest.mark.parametrize("case", ["start_box", "start_cylinder", "door_open", "drawer_open", "both_open_other_layout",
                                  "box_in_view", "cylinder_in_view"])
def test_depth_matches_sapien(depth_env, needs_render, case):
    """>= 95% of the head camera's pixels within 2 cm of SAPIEN's depth, robot included (its link
    poses from the SAPIEN robot), at episode starts, with the fridge door / drawer opened through
    their joints and with the object (tilted) right in front of the camera (each case's change
    covering >= 40 pixels)."""
    u = depth_env.unwrapped
    shape = "cylinder" if "cylinder" in case else "box"
    depth_env.reset(options={"episodes": [_episode_of_shape(u, shape, skip=3 if "other" in case else 0)]})
    if "open" in case:  # stand back in front of the receptacle, facing it, so the open part is in view
        kind = "cabinet" if case == "drawer_open" else "fridge"
        qpos = u.agent.robot.get_qpos().clone()
        qpos[0, 0:3] = torch.tensor(approach_pose(u.layouts[0], kind, lateral=0.3, extra=0.9), dtype=torch.float32)
        u.agent.robot.set_qpos(qpos)
    before = twin_depth(u)
    if case in ("door_open", "both_open_other_layout"):
        u.fridge.set_qpos(torch.tensor([[1.1]]))
    if case in ("drawer_open", "both_open_other_layout"):
        u.cabinet.set_qpos(torch.tensor([[0.4]]))
    if case.endswith("in_view"):
        cam = u._sensors["fetch_head"].camera.global_pose.raw_pose[0]
        fwd = quat_to_matrix(cam[3:])[:, 0]
        q = torch.tensor([0.9, 0.3, 0.2, 0.25])
        u.obj.set_pose(u.obj.pose.create_from_pq((cam[:3] + 0.25 * fwd)[None], (q / q.norm())[None]))
    changed = int(((twin_depth(u) - before).abs() > TOLERANCE).sum())
    if not case.startswith("start"):  # what the case changes is in view
        assert changed >= 40
    if "open" in case:  # the twin's door / drawer links sit where SAPIEN's do
        g = SceneGeometry.of(u.layouts)
        for (p, R), link in ((g.door_pose(u.fridge.get_qpos()[:, 0]), u.door_link),
                             (g.drawer_pose(u.cabinet.get_qpos()[:, 0]), u.drawer_link)):
            assert torch.allclose(p, link.pose.p, atol=1e-5)
            assert torch.allclose(R, quat_to_matrix(link.pose.q), atol=1e-5)
    raw = u._get_obs_sensor_data()
    frac, exact = agreement(u, raw), agreement(u, raw, exact=True)
    print(f"agreement {case}: {frac:.4f} within 2 cm, {exact:.4f} to the millimetre ({changed} pixels changed "
          "by the case)")
    assert frac >= AGREEMENT
    if case.startswith("start"):  # no robot in view: the same millimetres (truncated as the camera does)
        assert exact >= 0.99


@pytest.mark.slow
@pytest.mark.parametrize("env_id,seed", [("FetchPick-v0", 3), ("FetchOpenFridge-v0", 1),
                                         ("FetchOpenCabinet-v0", 2)])
def test_depth_matches_sapien_along_an_oracle_episode(needs_render, env_id, seed):
    """Every 25th step of an oracle episode (the arm reaching, grasping and in view) and its last."""
    from tasks.scripted import make_oracle

    e = gym.make(env_id, num_envs=1, obs_mode="depth", camera_size=64, split="eval", force_threshold=None,
                 rest_pose=REST_POSE)
    try:
        obs, _ = e.reset(seed=seed)
        u, oracle = e.unwrapped, make_oracle(e)
        fracs = [agreement(u, obs["sensor_data"])]
        for t in range(1, 500):
            obs, _, term, trunc, info = e.step(oracle.act())
            done = bool(info["success"][0]) or bool(term[0]) or bool(trunc[0])
            if t % 25 == 0 or done:
                fracs.append(agreement(u, obs["sensor_data"]))
            if done:
                break
    finally:
        e.close()
    print(f"agreement {env_id} seed {seed}: min {min(fracs):.4f} over {len(fracs)} frames: "
          f"{[round(f, 4) for f in fracs]}")
    assert min(fracs) >= AGREEMENT


def test_the_built_bodies_hold_exactly_the_shape_lists(env):
    """The SAPIEN bodies scene.py builds carry the boxes of tasks/world/shapes.py, in order, with
    the same poses and sizes (what the caster reads is what the simulator holds)."""
    import sapien

    env.reset(seed=4)
    u = env.unwrapped
    lay = u.layouts[0]

    def shapes_of(entity) -> list:
        comp = entity.find_component_by_type(sapien.physx.PhysxRigidBaseComponent)
        return [(s.local_pose.p, s.local_pose.q, s.half_size) for s in comp.collision_shapes]

    for entity, parts in ((u.static._objs[0], shapes.static_parts(lay)),
                          (u.door_link._objs[0].entity, shapes.door_parts(lay)),
                          (u.drawer_link._objs[0].entity, shapes.drawer_parts(lay))):
        built = shapes_of(entity)
        assert len(built) == len(parts)
        for (p, q, half), part in zip(built, parts):
            assert torch.allclose(torch.tensor(p), torch.tensor(part.center, dtype=torch.float32), atol=1e-6)
            assert torch.allclose(torch.tensor(q), torch.tensor(part.quat, dtype=torch.float32), atol=1e-6)
            assert torch.allclose(torch.tensor(half), torch.tensor(part.half, dtype=torch.float32), atol=1e-6)


def test_the_tile_cull_changes_no_pixel():
    """Random boxes around random cameras, at an image size that is no whole number of tiles:
    the culled, tiled cast equals a plain slab test of every box on every pixel."""
    g = torch.Generator().manual_seed(0)
    B, N, W, H = 6, 80, 13, 11
    center = torch.randn(B, N, 3, generator=g) * 2.0
    q = torch.randn(B, N, 4, generator=g)
    rot = quat_to_matrix(q)
    half = torch.rand(B, N, 3, generator=g) * 0.6 + 0.02
    valid = torch.rand(B, N, generator=g) > 0.2
    cam_q = torch.randn(B, 4, generator=g)
    cam_q = cam_q / cam_q.norm(dim=1, keepdim=True)
    cam_p = torch.randn(B, 3, generator=g) * 0.3
    got = cast_depth(boxes_only(center, rot, half, valid), cam_p, cam_q, W, H, 1.2, 0.05, 6.0)
    d = torch.einsum("bij,pj->bpi", quat_to_matrix(cam_q), camera_rays(W, H, 1.2).reshape(-1, 3))  # [B, P, 3]
    o = torch.einsum("bnji,bnj->bni", rot, cam_p[:, None] - center)[:, :, None]  # [B, N, 1, 3]
    dl = torch.einsum("bnji,bpj->bnpi", rot, d)
    t1, t2 = (-half[:, :, None] - o) / dl, (half[:, :, None] - o) / dl
    tmin, tmax = torch.minimum(t1, t2).amax(-1), torch.maximum(t1, t2).amin(-1)
    hit = (tmin <= tmax) & (tmin >= 0.05) & valid[:, :, None]
    ref = torch.where(hit, tmin, torch.full_like(tmin, math.inf)).amin(1)
    ref = torch.where(ref <= 6.0, ref, torch.zeros_like(ref)).reshape(B, H, W)
    assert (ref > 0).float().mean() > 0.2
    assert torch.allclose(got, ref, atol=1e-4)
