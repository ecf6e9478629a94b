"""The twin's Fetch forward kinematics (tasks/kinematic/fk.py) against SAPIEN's link poses on
physx_cpu, at random arm, torso and base configurations."""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

import tasks.world_envs  # noqa: F401  (registers the env ids)
from tasks.kinematic.fk import ACTIVE_JOINTS, EE_LINK, FetchKinematics, PinocchioLike, matrix_to_quat

LINKS = ("shoulder_lift_link", "elbow_flex_link", "wrist_flex_link", "wrist_roll_link", EE_LINK, "head_camera_link")


@pytest.fixture(scope="module")
def physx():
    e = gym.make("FetchRearrange-v0", num_envs=1, obs_mode="state", split="eval", force_threshold=None)
    e.reset(seed=0)
    yield e.unwrapped
    e.close()


def _random_qpos(rng, lim):
    lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -np.pi)
    hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], np.pi)
    q = rng.uniform(lo, hi)
    q[0:2] = rng.uniform(-3, 3, 2)
    return q


def test_active_joint_order_is_sapiens(physx):
    assert tuple(j.name for j in physx.agent.robot.active_joints) == ACTIVE_JOINTS


def test_link_poses_equal_sapien(physx):
    kin = FetchKinematics()
    robot = physx.agent.robot
    lim = robot.get_qlimits()[0].numpy()
    rng = np.random.default_rng(0)
    links = {l.name: l for l in robot.get_links()}
    worst_p, worst_q = 0.0, 0.0
    for _ in range(8):
        q = _random_qpos(rng, lim)
        robot.set_qpos(torch.tensor(q, dtype=torch.float32)[None])
        ours = kin.link_poses(torch.tensor(q, dtype=torch.float64)[None], LINKS)
        for name in LINKS:
            pose = links[name].pose
            p, R = ours[name]
            worst_p = max(worst_p, float(torch.linalg.norm(p[0].float() - pose.p[0])))
            qs, qo = pose.q[0].double(), matrix_to_quat(R)[0]
            d = min(float(torch.linalg.norm(qs - qo)), float(torch.linalg.norm(qs + qo)))
            worst_q = max(worst_q, 4 * math.asin(d / 2))  # the rotation angle between the two (stable near 0)
    assert worst_p < 1e-5, worst_p  # m (measured 1.1e-6 over 50 configs x 29 links)
    assert worst_q < 1e-5, worst_q  # rad (measured 8.9e-7)


def test_pinocchio_like_matches_sapiens_model(physx):
    robot = physx.agent.robot
    names = [l.name for l in robot.get_links()]
    ours = PinocchioLike(FetchKinematics(), names)
    pm = robot.create_pinocchio_model()
    ee = names.index(EE_LINK)
    rng = np.random.default_rng(1)
    lim = robot.get_qlimits()[0].numpy()
    for _ in range(4):
        q = _random_qpos(rng, lim)
        pm.compute_forward_kinematics(q)
        ours.compute_forward_kinematics(q)
        a, b = pm.get_link_pose(ee), ours.get_link_pose(ee)
        np.testing.assert_allclose(b.p, a.p, atol=1e-5)
        np.testing.assert_allclose(abs(np.dot(b.q, a.q)), 1.0, atol=1e-8)
        arm = [ACTIVE_JOINTS.index(n) for n in ACTIVE_JOINTS[5:13] if n != "head_tilt_joint"]
        np.testing.assert_allclose(ours.compute_single_link_local_jacobian(q, ee)[:3, arm],
                                   pm.compute_single_link_local_jacobian(q, ee)[:3, arm], atol=1e-5)


def test_joint_limits_equal_sapiens(physx):
    ours = FetchKinematics().qlimits()
    theirs = physx.agent.robot.get_qlimits()[0]
    assert torch.equal(torch.isinf(ours), torch.isinf(theirs))
    fin = torch.isfinite(theirs)
    torch.testing.assert_close(ours[fin], theirs[fin], atol=1e-5, rtol=0)
