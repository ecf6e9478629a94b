"""world.base_motion: under "navmesh" the base stops short of the static scene (furniture, the closed
fridge door and the handles, the walls), as the navmesh step filter of the setup the paper's numbers
came from keeps it; under "physical" physx's base presses on what it runs into."""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

import tasks.world_envs  # noqa: F401  (registers the env ids)
from tasks import layout as L
from tasks.kinematic import geometry
from tasks.kinematic.geometry import BASE_RADIUS, FRONT_PROTRUSION, SceneTensors
from tasks.world.base_motion import blocked_base_steps
from tasks.world.shapes import door_joint, door_parts, drawer_parts

DRIVE_STEPS = 120


def _one_box_scene(half=(0.5, 0.4), room=(4.0, 3.0)) -> SceneTensors:
    """A scene of one axis-aligned footprint at the origin in a room of the given half sizes."""
    z = torch.zeros(1, 1, 3)
    foot = torch.tensor([[[0.0, 0.0, 1.0, 0.0, half[0], half[1]]]])
    return SceneTensors(box_c=z, box_cs=torch.tensor([[[1.0, 0.0]]]), box_h=z, foot=foot, foot_open=foot,
                        room=torch.tensor([room]), surface=torch.zeros(1, 1, 7), drawer_axis=torch.zeros(1, 2))


def test_the_overlap_is_the_circles_depth_into_the_footprint_or_past_a_wall():
    g = _one_box_scene()
    xy = torch.tensor([[0.7, 0.0],  # 0.2 from the box's +x face: 0.3 - 0.2 deep
                       [0.5 + 0.25 * math.cos(0.6), 0.4 + 0.25 * math.sin(0.6)],  # 0.25 from the corner
                       [0.0, 0.0],  # centre inside: a radius deep
                       [3.8, 2.0],  # 0.2 from the +x wall: 0.1 past it
                       [2.0, -2.0]])  # clear of both
    g5 = SceneTensors(**{k: v.expand(5, *v.shape[1:]) for k, v in vars(g).items()})
    got = geometry.base_overlap(xy, 0.3, g5)
    assert torch.allclose(got, torch.tensor([0.1, 0.05, 0.3, 0.1, 0.0]), atol=1e-5)
    assert geometry.base_hits(xy, 0.3, g5).tolist() == [True, True, True, True, False]


def test_a_step_is_blocked_only_where_it_goes_deeper_into_the_scene():
    g = SceneTensors(**{k: v.expand(4, *v.shape[1:]) for k, v in vars(_one_box_scene()).items()})
    # heading -x (yaw pi), toward the box's +x face, or +x, away from it, at full speed (a step of
    # ~0.05 m)
    qpos = torch.tensor([[0.82, 0.0, math.pi],  # clear by 0.02: the step enters
                         [1.5, 0.0, math.pi],  # far: the step stays clear
                         [0.78, 0.0, 0.0],  # 0.02 inside the margin, driving out
                         [0.78, 0.0, math.pi]])  # 0.02 inside, driving deeper
    vel = torch.stack([torch.cos(qpos[:, 2]), torch.sin(qpos[:, 2])], 1)
    blocked = blocked_base_steps(qpos, vel, torch.ones(4), g)
    assert blocked.tolist() == [True, False, False, True]
    # at rest with no command the base does not move: nothing to block, even inside the margin
    assert not blocked_base_steps(qpos, torch.zeros(4, 2), torch.zeros(4), g).any()
    # a moving base is blocked by the step its speed carries it, whatever the command
    assert blocked_base_steps(qpos, vel, torch.zeros(4), g).tolist() == [True, False, False, True]


@pytest.mark.parametrize("seed", [0, 3, 11])
def test_the_footprints_hold_the_closed_door_and_the_handles(seed):
    """Every box of the closed fridge door (with its handle) and of the closed drawer's front and
    handle lies inside its piece's footprint row (FRONT_PROTRUSION), so a base that stops at the
    footprints never reaches them."""
    lay = L.make_layout(seed)
    g = SceneTensors.rows([lay], "cpu")
    rows = {"fridge": geometry.PIECES.index("fridge"), "cabinet": geometry.PIECES.index("cabinet")}
    for piece, parts, hinge in (("fridge", door_parts(lay), door_joint(lay)[0]), ("cabinet", drawer_parts(lay), None)):
        p = lay.pieces[piece]
        x, y, c, s, hx, hy = g.foot[0, rows[piece]].tolist()
        for part in parts:
            corners = np.array([[sx * part.half[0], sy * part.half[1]] for sx in (-1, 1) for sy in (-1, 1)])
            local = corners + np.array(part.center[:2])
            if hinge is not None:  # the door link's frame: at the hinge, the fridge's axes (closed)
                local = local + np.array(hinge[:2])
            world = p.to_world(local)
            fx = c * (world[:, 0] - x) + s * (world[:, 1] - y)
            fy = -s * (world[:, 0] - x) + c * (world[:, 1] - y)
            assert (np.abs(fx) <= hx + 1e-6).all() and (np.abs(fy) <= hy + 1e-6).all(), (piece, part)
    assert FRONT_PROTRUSION["fridge"] > FRONT_PROTRUSION["cabinet"] > 0


def test_the_closed_doors_reach_leaves_the_footprint_once_it_opens():
    lay = L.make_layout(0)
    g = SceneTensors.rows([lay, lay], "cpu")
    f, c = geometry.PIECES.index("fridge"), geometry.PIECES.index("cabinet")
    foot = geometry.base_footprints(g, torch.tensor([0.0, 1.0]), torch.tensor([0.0, 0.3]))
    assert torch.equal(foot[0], g.foot[0])  # both closed: the door's and the handle's reach
    assert torch.equal(foot[1, [f, c]], g.foot_open[1, [f, c]])  # both open: the boxes alone
    others = [k for k in range(len(geometry.PIECES)) if k not in (f, c)]
    assert torch.equal(foot[1, others], g.foot[1, others])
    for k, piece in ((f, "fridge"), (c, "cabinet")):  # the closed row reaches FRONT_PROTRUSION further out
        assert g.foot[0, k, 4] - g.foot_open[0, k, 4] == pytest.approx(FRONT_PROTRUSION[piece] / 2)
        p = lay.pieces[piece]
        assert g.foot_open[0, k, 4] == pytest.approx(p.size[0] / 2)
        assert g.foot_open[0, k, 0] == pytest.approx(p.x) and g.foot_open[0, k, 1] == pytest.approx(p.y)


def _drive_ahead(motion: str, seed: int) -> tuple:
    """The base drives straight ahead (forward 1) from the spawn of eval episode draw `seed` for
    DRIVE_STEPS steps, the arm tucked over the base. Returns the deepest base overlap with the
    static scene and the largest contact force on a robot link other than the wheels (N)."""
    env = gym.make("FetchPick-v0", num_envs=1, obs_mode="state", split="eval", force_threshold=None,
                   rest_pose="tucked", base_motion=motion)
    u = env.unwrapped
    try:
        env.reset(seed=seed)
        g = SceneTensors.rows(u.layouts, u.device)
        a = np.zeros(10, np.float32)
        a[7] = 1.0
        deepest, force = 0.0, 0.0
        for _ in range(DRIVE_STEPS):
            env.step(a)
            q = u.agent.robot.get_qpos()
            deepest = max(deepest, float(geometry.base_overlap(q[:, 0:2], BASE_RADIUS, g)[0]))
            force = max(force, float(u._contact_force_max()[0]))
        return deepest, force
    finally:
        env.close()


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_the_navmesh_base_stops_short_of_what_the_physical_base_presses_on(seed):
    deepest_phys, force_phys = _drive_ahead("physical", seed)
    deepest_nav, force_nav = _drive_ahead("navmesh", seed)
    assert deepest_phys > 0.005 and force_phys > 100.0  # physical: the base reaches the furniture
    assert deepest_nav == 0.0 and force_nav < 1.0  # navmesh: never inside the margin, no contact


def test_an_unknown_base_motion_is_refused_by_name():
    from tasks.kinematic.env import KinematicHomeEnv
    with pytest.raises(ValueError, match="unknown base_motion 'teleport'.*'physical', 'navmesh'"):
        gym.make("FetchPick-v0", num_envs=1, obs_mode="state", base_motion="teleport")
    with pytest.raises(ValueError, match="unknown base_motion 'teleport'"):
        KinematicHomeEnv(num_envs=1, task_names=["pick"], base_motion="teleport")


def test_a_dict_action_cannot_bypass_the_navmesh():
    env = gym.make("FetchPick-v0", num_envs=1, obs_mode="state", control_mode="pd_joint_delta_pos",
                   base_motion="navmesh")
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match="a dict action .* would bypass it"):
            env.step({"control_mode": "pd_joint_delta_pos", "action": np.zeros(13, np.float32)})
    finally:
        env.close()
