"""world.handle_hold: under "constraint" a held handle keeps the ee on it, as the reference's
point-to-point hold constraint does, where under "free" the ee is carried off and the grip breaks."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import tasks.world_envs  # noqa: F401  (registers the env ids)
from tasks.kinematic.env import KinematicHomeEnv
from tasks.kinematic.fk import ARM_JOINTS, EE_LINK
from tasks.scripted import make_oracle
from tasks.world.grasp import HOLD_MAX_JOINT_STEP

TURN_STEPS = 40


def _physx(hold):
    return gym.make("FetchOpenFridge-v0", num_envs=1, obs_mode="state", split="eval", force_threshold=None,
                    handle_hold=hold)


def _twin(hold):
    return KinematicHomeEnv(num_envs=1, task_names=["open_fridge"], split="eval", force_threshold=None,
                            handle_hold=hold)


def _turn_while_holding(env) -> tuple:
    """The oracle takes the fridge handle of eval episode 0; then the base turns (yaw +1, arm still,
    grip on) for TURN_STEPS steps, which swings the ee along the door's plane. Returns the steps that
    left the handle held and the largest ee-handle distance over them."""
    u = env.unwrapped if hasattr(env, "unwrapped") else env
    env.reset(seed=0)
    oracle = make_oracle(env)
    for _ in range(400):
        env.step(oracle.act())
        if bool(u.holding_fridge[0]):
            break
    assert bool(u.holding_fridge[0]), "the oracle did not take the handle"
    held, farthest = 0, 0.0
    for _ in range(TURN_STEPS):
        a = np.zeros(10, dtype=np.float32)
        a[8], a[9] = 1.0, 1.0
        env.step(a)
        if not bool(u.holding_fridge[0]):
            break
        held += 1
        farthest = max(farthest, float(torch.linalg.norm(u.ee_pos[0] - u.fridge_handle_pos()[0])))
    return held, farthest


@pytest.mark.slow
@pytest.mark.parametrize("make", [_physx, _twin], ids=["physx", "twin"])
def test_the_constraint_keeps_the_ee_on_a_handle_the_base_turns_away_from(make):
    free, constrained = make("free"), make("constraint")
    try:
        held_free, _ = _turn_while_holding(free)
        held, farthest = _turn_while_holding(constrained)
    finally:
        free.close()
        constrained.close()
    assert held_free < TURN_STEPS // 2  # free: the turn carries the ee off and the grip breaks
    assert held == TURN_STEPS and farthest < 0.15  # within the reference's hold_thresh throughout


def test_one_step_of_the_hold_puts_the_ee_on_the_handle_to_first_order():
    env = _twin("constraint")
    try:
        env.reset(seed=0)
        q = env.robot_qpos.clone()
        ee = env.kin.link_poses(q, (EE_LINK,))[EE_LINK][0]
        handle = ee + torch.tensor([[0.0, 0.02, -0.0224]])  # a held handle 3 cm off the ee
        env._held_handle_target = lambda: handle
        before = env.arm_target.clone()
        env._hold_ee_on_handle(torch.ones(1, dtype=torch.bool))
        dq = env.arm_target - before
        assert 0 < dq.abs().max() <= HOLD_MAX_JOINT_STEP
        q_after = q.clone()
        q_after[:, [env.kin.qindex[n] for n in ARM_JOINTS]] += dq
        ee_after = env.kin.link_poses(q_after, (EE_LINK,))[EE_LINK][0]
        # one damped Gauss-Newton step on the smooth chain: the error falls to second order
        assert float(torch.linalg.norm(handle - ee_after)) < 0.1 * float(torch.linalg.norm(handle - ee))
    finally:
        env.close()


def test_the_hold_moves_no_arm_where_nothing_is_held():
    env = _twin("constraint")
    try:
        env.reset(seed=0)
        before = env.arm_target.clone()
        env._hold_ee_on_handle(torch.zeros(1, dtype=torch.bool))
        assert torch.equal(env.arm_target, before)
    finally:
        env.close()


def test_an_unknown_handle_hold_is_refused_by_name():
    with pytest.raises(ValueError, match="unknown handle_hold 'glue'.*'free', 'constraint'"):
        _physx("glue")
    with pytest.raises(ValueError, match="unknown handle_hold 'glue'"):
        _twin("glue")


def test_the_constraint_is_refused_with_one_of_fetchs_own_control_modes():
    with pytest.raises(ValueError, match="handle_hold='constraint'.*control_mode 'pd_joint_delta_pos'"):
        gym.make("FetchOpenFridge-v0", num_envs=1, obs_mode="state", control_mode="pd_joint_delta_pos",
                 handle_hold="constraint")
