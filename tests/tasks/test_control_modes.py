"""ManiSkill's Fetch control modes in the world (issue 21): Fetch's own action layouts and ranges,
each dimension with its effect, the gripper dimension driving the suction grasp, and one line for a
mode the world refuses. suction_ctrl (the default, the paper's 10-D action) is tested in
test_world.py."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from mani_skill.agents.robots.fetch.fetch import Fetch
from tasks.world import HEAD_TILT, TORSO
from tasks.world.robot import CONTROL_MODES, FETCH_MODES, REFUSED_FETCH_MODES, SUCTION_CTRL

ARM = ["shoulder_pan_joint", "shoulder_lift_joint", "upperarm_roll_joint", "elbow_flex_joint", "forearm_roll_joint",
       "wrist_flex_joint", "wrist_roll_joint"]
BODY = ["head_pan_joint", "head_tilt_joint", "torso_lift_joint"]


def _make(mode, **kw):
    kw = {"obs_mode": "state", "split": "eval", "force_threshold": None, "release_rule": "free", **kw}
    return gym.make("FetchPick-v0", control_mode=mode, **kw)


def _qpos(u) -> dict:
    q = u.agent.robot.get_qpos()[0]
    return {j.name: float(q[i]) for i, j in enumerate(u.agent.robot.active_joints)}


def _base_yaw(u) -> float:
    return _qpos(u)["root_z_rotation_joint"]


@pytest.fixture(scope="module")
def delta_env():
    e = _make("pd_joint_delta_pos")
    e.reset(seed=0)
    yield e
    e.close()


@pytest.mark.slow
def test_the_world_takes_every_fetch_mode_but_the_two_broken_ones(delta_env):
    fetch_modes = Fetch._controller_configs.fget(delta_env.unwrapped.agent)
    assert set(FETCH_MODES) | set(REFUSED_FETCH_MODES) == set(fetch_modes)
    assert not set(FETCH_MODES) & set(REFUSED_FETCH_MODES)
    assert CONTROL_MODES[0] == SUCTION_CTRL


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["pd_ee_delta_pose_align", "pd_joint_pos_vel", "joystick"])
def test_a_mode_the_world_cannot_run_is_refused_in_one_line(mode):
    with pytest.raises(ValueError) as e:
        _make(mode)
    msg = str(e.value)
    assert "\n" not in msg and repr(mode) in msg and str(CONTROL_MODES) in msg


@pytest.mark.slow
def test_default_is_the_10d_suction_ctrl():
    env = _make(None)
    try:
        assert env.unwrapped.control_mode == SUCTION_CTRL
        assert env.unwrapped.single_action_space == gym.spaces.Box(-1.0, 1.0, (10,), np.float32)
    finally:
        env.close()


@pytest.mark.slow
def test_fetch_layout_of_pd_joint_delta_pos(delta_env):
    u = delta_env.unwrapped
    assert u.agent.controller.action_mapping == {"arm": (0, 7), "gripper": (7, 8), "body": (8, 11), "base": (11, 13)}
    assert u.single_action_space == gym.spaces.Box(-1.0, 1.0, (13,), np.float32)
    with pytest.raises(ValueError, match=r"action must have 13 entries in control_mode 'pd_joint_delta_pos'"):
        delta_env.step(np.zeros(10, dtype=np.float32))


@pytest.mark.slow
def test_every_dimension_of_pd_joint_delta_pos_moves_its_joint(delta_env):
    """Each of the 13 dimensions at +1 (the rest neutral: fingers open) moves its own joint by
    Fetch's range, and the torso and head hold still at a neutral action."""
    delta_env.reset(seed=3)
    u = delta_env.unwrapped
    neutral = np.zeros(13, dtype=np.float32)
    neutral[7] = 1.0  # fingers open, as at the start
    for _ in range(5):
        delta_env.step(neutral)
    q = _qpos(u)
    assert q["torso_lift_joint"] == pytest.approx(TORSO, abs=0.01)
    assert q["head_tilt_joint"] == pytest.approx(HEAD_TILT, abs=0.01)
    for d, joint in enumerate(ARM + ["gripper"] + BODY):
        a = neutral.copy()
        a[d] = 1.0 if joint != "gripper" else -1.0  # fingers: -1 closes them
        before = _qpos(u)
        delta_env.step(a)
        delta_env.step(a)
        after = _qpos(u)
        if joint == "gripper":
            assert after["l_gripper_finger_joint"] < before["l_gripper_finger_joint"] - 0.01
            delta_env.step(neutral)  # open again (and release)
            continue
        moved = after[joint] - before[joint]
        limit_hit = joint == "torso_lift_joint" and before[joint] > 0.386 - 0.1
        assert moved > (0.0 if limit_hit else 0.03), (joint, moved)
        others = [j for j in ARM + BODY if j != joint]
        assert max(abs(after[j] - before[j]) for j in others) < abs(moved), joint
    x0, y0 = _qpos(u)["root_x_axis_joint"], _qpos(u)["root_y_axis_joint"]
    a = neutral.copy()
    a[11] = 1.0  # base forward (1 m/s at +1)
    for _ in range(4):
        delta_env.step(a)
    q = _qpos(u)
    assert np.hypot(q["root_x_axis_joint"] - x0, q["root_y_axis_joint"] - y0) > 0.05
    yaw0 = _base_yaw(u)
    a = neutral.copy()
    a[12] = 1.0  # base yaw (3.14 rad/s at +1)
    for _ in range(2):
        delta_env.step(a)
    assert _base_yaw(u) - yaw0 > 0.1


@pytest.mark.slow
def test_pd_joint_pos_moves_the_arm_to_the_commanded_positions():
    env = _make("pd_joint_pos")
    try:
        env.reset(seed=4)
        u = env.unwrapped
        lim = u.agent.robot.get_qlimits()[0]
        names = [j.name for j in u.agent.robot.active_joints]
        arm_lim = np.array([lim[names.index(j)].tolist() for j in ARM])
        assert np.array_equal(u.single_action_space.low[:7], arm_lim[:, 0].astype(np.float32))  # Fetch's range
        start = np.array([_qpos(u)[j] for j in ARM])
        # a reach from the rest pose, clear of the robot's own body
        target = start + np.array([0.0, -0.3, 0.1, -0.5, 0.2, -0.5, 0.3])
        a = np.zeros(13, dtype=np.float32)
        a[:7] = target
        a[7] = 1.0
        for _ in range(30):
            env.step(a)
        reached = np.array([_qpos(u)[j] for j in ARM])
        assert np.abs(reached - target).max() < 0.05, reached - target
    finally:
        env.close()


def _object_at_ee(u):
    from mani_skill.utils.structs import Pose

    u.obj.set_pose(Pose.create_from_pq(u.ee_pos.clone() + torch.tensor([[0.0, 0.0, 0.1]])))
    u.obj.set_linear_velocity(torch.zeros(1, 3))
    u._invalidate()


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["pd_joint_delta_pos", "pd_ee_delta_pos"])
def test_closing_the_gripper_grips_with_suction_and_opening_releases(mode):
    env = _make(mode, force_threshold=30000.0)
    try:
        env.reset(seed=5)
        u = env.unwrapped
        grip = u.agent.controller.action_mapping["gripper"][0]
        a = np.zeros(env.action_space.shape, dtype=np.float32)
        a[grip] = 1.0  # fingers open: no grasp
        _object_at_ee(u)
        env.step(a)
        assert not u.holding_obj[0]
        a[grip] = -1.0  # fingers closed: the suction grips
        _object_at_ee(u)
        _, _, term, _, info = env.step(a)
        assert u.holding_obj[0] and info["picked"][0]
        for _ in range(10):  # the fingers close on the held object without breaking the force limit
            _, _, term, _, info = env.step(a)
        assert u.holding_obj[0] and not info["fail"][0] and float(info["force"][0]) < 30000.0
        a[grip] = 1.0
        env.step(a)
        assert not u.holding_obj[0]
    finally:
        env.close()


@pytest.mark.slow
def test_pd_ee_delta_pos_moves_the_ee_along_the_commanded_axis():
    env = _make("pd_ee_delta_pos")
    try:
        env.reset(seed=6)
        u = env.unwrapped
        a = np.zeros(9, dtype=np.float32)
        a[3] = 1.0
        env.step(a)
        p0 = u.ee_pos[0].clone()
        a[2] = 1.0  # +z in the arm's root frame (a target 0.1 m above the ee each step at +1)
        for _ in range(3):
            env.step(a)
        dp = u.ee_pos[0] - p0
        assert dp[2] > 0.04 and dp[2] > dp[:2].abs().max()
    finally:
        env.close()


@pytest.mark.slow
@pytest.mark.parametrize("mode", FETCH_MODES)
def test_every_accepted_mode_runs_random_actions(mode):
    env = _make(mode)
    try:
        env.reset(seed=7)
        u = env.unwrapped
        q0 = u.agent.robot.get_qpos().clone()
        env.action_space.seed(0)
        for _ in range(10):
            obs, rew, *_ = env.step(env.action_space.sample())
        q1 = u.agent.robot.get_qpos()
        assert torch.isfinite(q1).all() and torch.isfinite(obs).all() and torch.isfinite(rew).all()
        assert (q1 - q0).abs().max() > 0.05
    finally:
        env.close()
