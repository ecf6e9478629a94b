"""world.force_rule: what the training force limit is compared with. "accumulated" is the measure of
the setup the paper's numbers came from (habitat-lab's RobotForce / ForceTerminate: the episode's
sum of the rises of the robot's largest contact force, each over 20 N); "instant" is the step's
largest robot-link force. The math against hand-computed sums, then the rule reaching both backends."""
from __future__ import annotations

import gymnasium as gym
import pytest
import torch

import tasks.world_envs  # noqa: F401  (registers the env ids)
from tasks.catalog import FORCE_RISE_MIN, force_kind
from tasks.world.options import force_limits
from tasks.world.progress import accumulate_force_rises


def _run(forces, rise_min=FORCE_RISE_MIN):
    level = accum = torch.zeros(len(forces[0]))
    sums = []
    for f in forces:
        level, accum = accumulate_force_rises(level, accum, torch.tensor(f, dtype=torch.float32), rise_min)
        sums.append(accum.tolist())
    return sums


def test_rises_add_up_from_the_last_counted_level_and_a_fall_lowers_it():
    # +100; +10 is under 20 N (not counted, the level stays 100); fall to 50; +150; fall to 190; +810
    assert [s[0] for s in _run([[100], [110], [50], [200], [190], [1000]])] == [100, 100, 100, 250, 250, 1060]


def test_small_rises_in_a_row_count_once_they_pass_the_minimum_together():
    # 15 and 30 over level 0: the first is not counted, the second (30 > 20) is, from level 0
    assert [s[0] for s in _run([[15], [30], [30], [45], [60]])] == [0, 30, 30, 30, 60]


def test_a_constant_press_counts_once_and_each_env_keeps_its_own_sum():
    sums = _run([[500, 0], [500, 300], [500, 0], [500, 300]])
    assert sums[-1] == [500, 600]  # one press held; two bumps of 300


def _physx_world(rule, limit):
    return gym.make("FetchPick-v0", num_envs=1, obs_mode="state", split="train", force_threshold=limit,
                    force_rule=rule)


def _twin_world(rule, limit):
    from tasks.kinematic.env import KinematicHomeEnv

    return KinematicHomeEnv(num_envs=1, task_names=["pick"], split="train", force_threshold=limit, force_rule=rule)


def _force_endings(env, forces):
    """Steps (index) on which the force limit fails the episode, with the world's contact force
    replaced by the given sequence; a reset after the first such step."""
    world = getattr(env, "unwrapped", env)
    seq = iter(forces)
    world._contact_force_max = lambda: torch.tensor([next(seq)] * world.num_envs, dtype=torch.float32)
    env.reset(seed=0)
    ends = []
    for t in range(len(forces)):
        _, _, term, _, info = env.step(torch.zeros(1, 10))
        if bool(info["fail_force"][0]):
            ends.append(t)
            env.reset(seed=0)
    return ends


@pytest.mark.parametrize("backend", [_physx_world, _twin_world])
def test_repeated_bumps_end_an_episode_only_under_the_accumulated_rule_and_a_reset_clears_the_sum(backend):
    bumps = [150.0, 0.0] * 5  # bumps of 150 N against a 400 N limit: the third passes it (450 N in all)
    env = backend("accumulated", 400.0)
    try:
        assert _force_endings(env, bumps) == [4]  # after the reset the next two bumps sum to 300 N only
    finally:
        env.close()
    env = backend("instant", 400.0)
    try:
        assert _force_endings(env, bumps) == []
        assert _force_endings(env, [150.0, 450.0]) == [1]  # one step over the limit
    finally:
        env.close()


def test_the_oracle_stays_far_below_the_reference_limit_of_the_skills():
    # habitat-lab's skill tasks end at 10 kN accumulated; the oracle presses far less in this world
    from tasks.scripted import run_episode

    env = _physx_world("accumulated", 10_000.0)
    try:
        u = env.unwrapped
        eps = u.episodes[u.unique_specs[0].name]
        for k in range(3):
            sums = []
            res = run_episode(env, eps[k], seed=k, on_step=lambda e, o, i, a: sums.append(float(u.force_accum[0])))
            assert res["success"] and max(sums) < 1_000.0
    finally:
        env.close()


def test_each_task_kind_has_its_own_limit_the_reference_values_on_train_and_none_on_eval():
    assert (force_kind("rearrange"), force_kind("category_pick")) == ("main", "main")
    assert {force_kind(t) for t in ("pick", "place", "open_fridge", "open_cabinet", "pick_from_fridge",
                                    "coordinate_pick")} == {"skill"}
    assert force_limits("auto", "same", "train") == {"main": 30_000.0, "skill": 10_000.0}
    assert force_limits("auto", "same", "eval") == {"main": None, "skill": None}
    assert force_limits(400, "same", "train") == {"main": 400.0, "skill": 400.0}  # one limit for both kinds
    assert force_limits(None, 5_000, "eval") == {"main": None, "skill": 5_000.0}
    with pytest.raises(ValueError, match="skill_force_threshold must be a positive number.*got -1"):
        force_limits("auto", -1, "train")
    with pytest.raises(ValueError, match="force_threshold must be a positive number, None or 'auto', got 'x'"):
        force_limits("x", "same", "train")


def test_a_batch_of_main_and_skill_tasks_ends_each_episode_at_its_own_kinds_limit():
    # the twin hosts both kinds in one batch, as the GPU path does: 150 N bumps against a 400 N skill
    # limit and a 1 kN main-task one end the Pick episode on the third bump, Rearrange's on the seventh
    from tasks.kinematic.env import KinematicHomeEnv

    env = KinematicHomeEnv(num_envs=2, task_names=["rearrange", "pick"], split="train", force_threshold=1_000.0,
                           skill_force_threshold=400.0, force_rule="accumulated")
    assert env.force_limit_per_env().tolist() == [1_000.0, 400.0]
    auto = KinematicHomeEnv(num_envs=2, task_names=["rearrange", "pick"], split="train")
    assert auto.force_limit_per_env().tolist() == [30_000.0, 10_000.0] and auto.force_rule == "accumulated"
    seq = iter([150.0, 0.0] * 7)
    env._contact_force_max = lambda: torch.full((2,), next(seq))
    env.reset(seed=0)
    ends = {0: [], 1: []}
    for t in range(14):
        _, _, _, _, info = env.step(torch.zeros(2, 10))
        for b in (0, 1):
            if bool(info["fail_force"][b]):
                ends[b].append(t)
    assert ends[1][0] == 4 and ends[0][0] == 12


def test_an_unknown_force_rule_is_refused_by_name():
    with pytest.raises(ValueError, match="unknown force_rule 'peak'.*'accumulated', 'instant'"):
        _physx_world("peak", 400.0)
