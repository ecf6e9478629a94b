"""Regression hashes of the world: a short seeded trajectory per task, with fixed pseudo-random
actions (arm, base and grip), must give the same observations, rewards, episode ends and info as
when the hashes were recorded. A refactor of the world or its task specs must leave them in place;
a change that is meant to alter the world updates them in the same commit, saying why."""
from __future__ import annotations

import hashlib

import gymnasium as gym
import numpy as np
import pytest
import torch

import tasks.world_envs  # noqa: F401  (registers the env ids)
from tests.marks import skip_unless_golden_platform

INFO_KEYS = ("success", "fail", "released", "fail_force", "wrong_pick", "picked", "opened", "placed", "holding",
             "plan_receptacle", "plan_picked", "plan_opened", "plan_holding", "plan_stage", "ee_at_rest",
             "receptacle_open", "stage_steps", "task_id", "force")
STEPS = 30

# Per world: "tucked" (the tucked arm, ManiSkill's self-colliding Fetch) was the default until
# 2026-12-24, "forward" (the forward arm, self-colliding) until "no_self_collision" (the forward
# arm without self-collision, world.self_collision=false), which was the default until the
# "default" world (the held handle's hold constraint and the navmesh-bound base,
# world.handle_hold=constraint, world.base_motion=navmesh) was recorded. All are kept, so each
# earlier world is shown unchanged by the switches.
BEFORE_HOLD = dict(handle_hold="free", base_motion="physical")
WORLDS = {"tucked": dict(rest_pose="tucked", self_collision=True, **BEFORE_HOLD),
          "forward": dict(rest_pose="forward", self_collision=True, **BEFORE_HOLD),
          "no_self_collision": dict(rest_pose="forward", self_collision=False, **BEFORE_HOLD),
          "default": dict(rest_pose="forward", self_collision=False)}
GOLDEN = {"tucked": {
    "FetchRearrange-v0": "821bf4c421417a9cd296f85a01853bc212e3dd9e803cbef474f401d99a3b416f",
    "FetchPick-v0": "4940a379ca7b0a5423d48e3e16462501aba4181b6f0e4f937b712c2b12441cce",
    "FetchPlace-v0": "a370b4763f0bb707e21d866ae9cd9c6cffa2732f71b8d8c489c82c0b3e8d862b",
    "FetchOpenFridge-v0": "1e5cc165ec173fc901b8788b36be2fafd837fd49fa799fbfbea6cd75edf1f92f",
    "FetchOpenCabinet-v0": "cda051c9feab63da7498bf3e615efd6ce2bc89edd4180726ddb88b96ae0423b4",
    "FetchPickFromFridge-v0": "074c83534ad0d20a36b85d198a2c26482914f1dbaf16dfe2431941e9fca3174f",
    "FetchCoordinatePick-v0": "9b8dfe0d5fee2ae220de13d0f302d1f154ac887fd99a15bd56aff2aefabba154",
}, "forward": {
    "FetchCoordinatePick-v0": "83af98277338dffa7c110fa9409cf21672ed0e793befb40824e43399a2b7db3a",
    "FetchOpenCabinet-v0": "67672f0e8abc86253f72f3cf0ffa7868b318467821811dc0b8c0e47c5da76788",
    "FetchOpenFridge-v0": "42c19a59068f0c303265653af5b49168d6900bc4462de87a94ce553fe10ee3b1",
    "FetchPick-v0": "7a99d11c077d3509510b055ae3e2caff72d07b42d91f87d5c5aa649c8ae45e43",
    "FetchPickFromFridge-v0": "1b95a990e2b0240101d2e267f2cc1cca71f21f3baa0706f9a0bbe8630639c855",
    "FetchPlace-v0": "b7a75ef5b90b1bb20bd011c0f63627d1d80f3ec345bb4dde1add75d18a449904",
    "FetchRearrange-v0": "ae8db1d984430717e912404330bf885525e5a1ab65475aba2445a5dc7aad8893",
}}
# The no_self_collision world's 30 random steps never press one robot link on another, and the
# default world's never hold a handle nor bring the base to the furniture: their hashes are forward's.
GOLDEN["no_self_collision"] = dict(GOLDEN["forward"])
GOLDEN["default"] = dict(GOLDEN["forward"])

ORACLE_STEPS = 400
ORACLE_GOLDEN = {"tucked": {
    ("FetchRearrange-v0", 1): "c4d5157dc696b62d1bf48c391863a3c076143b7d1fbe468dd1a8a3c23d35f4d1",
    ("FetchOpenCabinet-v0", 0): "354464db33bde4845d6ca32af105144f1366f791cb5d3d63880d2d053ec7aa01",
    ("FetchPlace-v0", 0): "6c9d1151766ff2c7af45066d2c006e47c61ef2a6ba1e8f060856405244838873",
}, "forward": {
    ("FetchOpenCabinet-v0", 0): "0a497b5ec1aa479f2f8d08a4823e263f8b8285df45384c2b048887782b1d0f38",
    ("FetchPlace-v0", 0): "ba37b53fb5d0423922e497e49ed45870dc7074f75c8e99abe53a93893f8c83f7",
    ("FetchRearrange-v0", 1): "4bda38d6e90a1de138463074ca747d64aca3b9762d92e773cd3e91e3c7b7c590",
}, "no_self_collision": {  # the oracle carries the arm tucked: its gripper and elbow pressed on the torso (<= 440 N)
    ("FetchOpenCabinet-v0", 0): "751418da469e61131f4f9d1fbc984c47657e2013ffa157d443eca863c6ba6e5f",
    ("FetchPlace-v0", 0): "bd9a23f45d9e25cc84fad0afec93f96f0ddc5ffae21e80209cda151a99773baa",
    ("FetchRearrange-v0", 1): "e62e10d3b0a47bde9d39a2bf1dfd1f572839d0d80920f4f5d576c8bcba14e09d",
}, "default": {  # the handle hold and the navmesh move the oracle's handle and base steps
    ("FetchOpenCabinet-v0", 0): "9e17ff3c088c4e7737837f1f57829003c09574a8f2aea86666744aa798a4131c",
    ("FetchPlace-v0", 0): "bd9a23f45d9e25cc84fad0afec93f96f0ddc5ffae21e80209cda151a99773baa",
    ("FetchRearrange-v0", 1): "92e408cd2ec7ecc63c5baed5e521dcccd1711df00f37ad69da5a78c62550ce29",
}}


def _update(h, x) -> None:
    a = np.ascontiguousarray(torch.as_tensor(x).detach().cpu().numpy())
    h.update(str((a.dtype, a.shape)).encode())
    h.update(a.tobytes())


def trajectory_hash(env_id: str, world: str, seed: int = 3) -> str:
    env = gym.make(env_id, num_envs=1, obs_mode="state", split="eval", force_threshold=30000.0, target_frame="ee",
                   **WORLDS[world])
    try:
        h = hashlib.sha256()
        obs, info = env.reset(seed=seed)
        _update(h, obs)
        for k in INFO_KEYS:
            _update(h, info[k])
        rng = np.random.default_rng(seed)
        for t in range(STEPS):
            a = rng.uniform(-1.0, 1.0, 10).astype(np.float32)
            a[9] = 1.0 if (t // 5) % 2 == 0 else -1.0  # grip on and off in runs of 5 steps
            obs, reward, terminated, truncated, info = env.step(a)
            for x in (obs, reward, terminated, truncated):
                _update(h, x)
            for k in INFO_KEYS:
                _update(h, info[k])
            if bool(terminated[0]) or bool(truncated[0]):
                obs, info = env.reset(seed=seed + t + 1)
                _update(h, obs)
        return h.hexdigest()
    finally:
        env.close()


def oracle_hash(env_id: str, episode_index: int, world: str) -> str:
    """The scripted oracle's episode: it grasps, drives handles, places and pays every reward term."""
    from tasks.scripted import run_episode

    env = gym.make(env_id, num_envs=1, obs_mode="state", split="eval", force_threshold=None, target_frame="ee",
                   **WORLDS[world])
    try:
        h = hashlib.sha256()

        def on_step(env_, obs, info, a):
            _update(h, obs)
            _update(h, a)
            for k in INFO_KEYS:
                _update(h, info[k])

        u = env.unwrapped
        u.reset(seed=0)
        res = run_episode(env, u.episode_list(0)[episode_index], seed=0, max_steps=ORACLE_STEPS, on_step=on_step)
        h.update(repr((res["success"], res["steps"], res["ret"])).encode())
        return h.hexdigest()
    finally:
        env.close()


ORACLE_CASES = [(world, env_id, i) for world, table in ORACLE_GOLDEN.items() for env_id, i in sorted(table)]
TRAJECTORY_CASES = [(world, env_id) for world, table in GOLDEN.items() for env_id in sorted(table)]


@pytest.mark.parametrize("world,env_id,episode_index", ORACLE_CASES)
def test_an_oracle_episode_keeps_its_hash(world, env_id, episode_index):
    skip_unless_golden_platform()
    assert oracle_hash(env_id, episode_index, world) == ORACLE_GOLDEN[world][env_id, episode_index]


@pytest.mark.parametrize("world,env_id", TRAJECTORY_CASES)
def test_a_seeded_trajectory_keeps_its_hash(world, env_id):
    skip_unless_golden_platform()
    assert trajectory_hash(env_id, world) == GOLDEN[world][env_id]


def test_every_world_has_hashes_for_the_same_cases():
    assert GOLDEN.keys() == ORACLE_GOLDEN.keys() == WORLDS.keys()
    for world in WORLDS:
        assert GOLDEN[world].keys() == GOLDEN["tucked"].keys()
        assert ORACLE_GOLDEN[world].keys() == ORACLE_GOLDEN["tucked"].keys()


if __name__ == "__main__":  # prints the tables above, to record them
    import sys

    for world in sys.argv[1:] or WORLDS:
        print(world)
        for env_id in sorted(GOLDEN["tucked"]):
            print(f'    "{env_id}": "{trajectory_hash(env_id, world)}",')
        for env_id, i in sorted(ORACLE_GOLDEN["tucked"]):
            print(f'    ("{env_id}", {i}): "{oracle_hash(env_id, i, world)}",')
