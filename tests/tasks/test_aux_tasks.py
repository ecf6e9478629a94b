"""Aux tasks (tasks/aux_tasks.py), Category / Coordinate Pick (tasks/category_pick.py) and their
oracles (tasks/scripted/aux.py), on CPU (physx_cpu, state observations unless stated)."""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from mani_skill.utils.structs import Pose

import tasks.world_envs  # noqa: F401  (registers the env ids)
from tasks import aux_tasks as A
from tasks import category_pick as CP
from tasks import episodes as E
from tasks import world as W
from tasks.multitask.base import FINAL_FLAGS, plan_info_numpy
from tasks.objects import NUM_CATEGORIES
from tasks.scripted import make_oracle, run_episode

AUX_IDS = {"FetchPick-v0": "pick", "FetchPlace-v0": "place", "FetchOpenFridge-v0": "open_fridge",
           "FetchOpenCabinet-v0": "open_cabinet", "FetchPickFromFridge-v0": "pick_from_fridge",
           "FetchCategoryPick-v0": "category_pick", "FetchCoordinatePick-v0": "coordinate_pick"}
HORIZONS = {"FetchOpenFridge-v0": 600, "FetchOpenCabinet-v0": 600}


@pytest.fixture(scope="module")
def envs():
    made = {}

    def get(env_id):
        if env_id not in made:
            made[env_id] = gym.make(env_id, num_envs=1, obs_mode="state", split="eval", force_threshold=None,
                                    reward_mode="dense")
        return made[env_id]
    yield get
    for e in made.values():
        e.close()


@pytest.fixture(scope="module")
def eval_eps():
    return E.load_episodes("eval")


def _episodes(env):
    u = env.unwrapped
    return u.episodes[u.unique_specs[0].name]


# ---------------------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("env_id", list(AUX_IDS))
def test_resets_steps_finite(envs, env_id):
    env = envs(env_id)
    u = env.unwrapped
    assert u.unique_specs[0].name == AUX_IDS[env_id]
    assert gym.registry[env_id].max_episode_steps == HORIZONS.get(env_id, 700)
    obs, info = env.reset(seed=3)
    assert torch.isfinite(obs).all()
    rng = np.random.default_rng(0)
    for _ in range(3):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 10).astype(np.float32))
        assert r.shape == (1,) and torch.isfinite(r).all()
        assert info["success"].dtype == torch.bool and info["success"].shape == (1,)
        assert torch.isfinite(obs).all()
    for k in ("plan_receptacle", "plan_picked", "plan_opened", "plan_holding", "plan_stage", "task_id"):
        assert k in info


def test_spawn_bounds_of_derived_episodes(eval_eps):
    bounds = {"pick": ("obj", 3.0, math.inf), "place": ("goal", 3.0, math.inf),
              "pick_from_fridge": ("obj", 0.0, 2.0), "category_pick": ("obj", 0.0, 2.0),
              "coordinate_pick": ("obj", 0.0, 2.0)}
    for name, (ref, lo, hi) in bounds.items():
        eps = A.derive_episodes(A.aux_spec(name), eval_eps)
        assert len(eps) >= 50, name
        d = np.array([A.spawn_distance(e, ref) for e in eps])
        assert (d >= lo).all() and (d < hi).all(), name
        for e in eps[:40]:
            assert E.robot_pose_free(A._layout(e["layout"]), e["spawn"][:2]), name
    for name in ("pick", "category_pick", "coordinate_pick"):  # objects on open surfaces, every layout
        eps = A.derive_episodes(A.aux_spec(name), eval_eps)
        assert {e["obj_receptacle"] for e in eps} <= {"counter", "table", "side_table"}
        assert {e["kind"] for e in eps} == {"plain"} and {e["layout"] for e in eps} == set(E.EVAL_LAYOUTS)
    assert {e["kind"] for e in A.derive_episodes(A.aux_spec("pick_from_fridge"), eval_eps)} == {"open_fridge"}
    for name, q in (("open_fridge", "fridge_qpos"), ("open_cabinet", "drawer_qpos")):
        eps = A.derive_episodes(A.aux_spec(name), eval_eps)
        assert all(e[q] == 0.0 for e in eps) and {e["layout"] for e in eps} == set(E.EVAL_LAYOUTS)
    # deterministic, and the eval layouts stay disjoint from the training ones
    a = A.derive_episodes(A.aux_spec("pick"), eval_eps)
    A._DERIVED.clear()
    assert A.derive_episodes(A.aux_spec("pick"), eval_eps) == a
    assert {e["layout"] for e in a} <= set(E.EVAL_LAYOUTS)


@pytest.mark.slow
@pytest.mark.parametrize("env_id,ref,lo,hi", [("FetchPick-v0", "obj", 3.0, math.inf),
                                              ("FetchPlace-v0", "goal", 3.0, math.inf),
                                              ("FetchPickFromFridge-v0", "obj", 0.0, 2.0),
                                              ("FetchCategoryPick-v0", "obj", 0.0, 2.0)])
def test_spawn_bounds_in_env(envs, env_id, ref, lo, hi):
    env = envs(env_id)
    u = env.unwrapped
    for s in range(3):
        env.reset(seed=s)
        base = u.base_pose[0].numpy()
        p = (u.obj_start if ref == "obj" else u.goal_pos)[0].numpy()
        d = float(np.hypot(*(base[:2] - p[:2])))
        assert lo <= d < hi + 1e-3, (env_id, d)


@pytest.mark.slow
def test_place_starts_with_object_held(envs):
    env = envs("FetchPlace-v0")
    u = env.unwrapped
    for s in range(3):
        _, info = env.reset(seed=s)
        assert bool(u.holding_obj[0]) and bool(info["plan_holding"][0]) and bool(info["plan_picked"][0])
        assert float(torch.linalg.norm(u.obj_pos[0] - u.ee_pos[0])) < W.GRASP_DIST
        a = np.zeros(10, np.float32)
        a[9] = 1.0  # keep the grip
        for _ in range(5):
            env.step(a)
        assert bool(u.holding_obj[0]) and float(torch.linalg.norm(u.obj_pos[0] - u.ee_pos[0])) < W.GRASP_DIST
        a[9] = -1.0
        env.step(a)
        assert bool(u.holding_obj[0])  # far from the goal a release is ignored (the habitat rule)


@pytest.mark.slow
def test_receptacle_start_states(envs):
    u = envs("FetchPickFromFridge-v0").unwrapped
    for s in range(3):
        envs("FetchPickFromFridge-v0").reset(seed=s)
        assert float(u.fridge_qpos[0]) >= W.FRIDGE_OPEN_THRESHOLD
        assert u.current_episodes[0]["obj_receptacle"] == "fridge" and not bool(u.holding_obj[0])
    for env_id, attr in (("FetchOpenFridge-v0", "fridge_qpos"), ("FetchOpenCabinet-v0", "drawer_qpos")):
        env = envs(env_id)
        env.reset(seed=1)
        assert abs(float(getattr(env.unwrapped, attr)[0])) < 1e-3
        assert not bool(env.unwrapped.receptacle_open()[0])
        assert int(env.unwrapped.receptacle[0]) == (1 if attr == "fridge_qpos" else 2)


@pytest.mark.slow
def test_category_pick_observations_and_distractors(envs):
    cat, coord = envs("FetchCategoryPick-v0"), envs("FetchCoordinatePick-v0")
    for env, masked in ((cat, True), (coord, False)):
        u = env.unwrapped
        obs, _ = env.reset(seed=5)
        c = u.contract_obs(obs)
        assert c["state"].shape == (1, W.STATE_DIM) and c["target_onehot"].shape == (1, NUM_CATEGORIES)
        assert int(c["target_onehot"].argmax()) == u.categories[0] and float(c["target_onehot"].sum()) == 1.0
        assert torch.equal(c["task_onehot"], torch.ones(1, 1))
        assert (float(c["state"][0, :3].abs().sum()) == 0.0) == masked
        tgt = u.obj_pos[0].numpy()
        cats = u.distractor_cats[0]
        assert len(set(cats)) == CP.NUM_DISTRACTORS and u.categories[0] not in cats
        pts = [tgt[:2]] + [d.pose.p[0, :2].numpy() for d in u.distractors]
        for i in range(len(pts)):
            for j in range(i):
                assert np.linalg.norm(pts[i] - pts[j]) >= CP.MIN_SEPARATION - 1e-4
        for d in u.distractors:
            assert float(d.pose.p[0, 2]) > 0.5  # on a receptacle surface, not the floor


@pytest.mark.slow
@pytest.mark.parametrize("grip,target_in_reach", [(1.0, False), (-1.0, False), (1.0, True)])
def test_a_grip_at_a_distractor_ends_the_category_pick_episode_as_a_failure(envs, grip, target_in_reach):
    """A distractor held just under the ee: a step with grip on is a wrong pick (failure, episode
    over) while the target is out of reach; grip off is nothing; with the target in reach too
    the grip takes the target, which is no wrong pick (and, the arm being at rest, a success).
    A reset clears the flag."""
    env = envs("FetchCategoryPick-v0")
    u = env.unwrapped
    _, info = env.reset(seed=3)
    assert not bool(info["wrong_pick"][0])
    ee = u.ee_pos[0].clone()
    assert float(torch.linalg.norm(u.obj_pos[0] - ee)) > 3 * W.GRASP_DIST
    # 0.1 m from the ee on either side: both in reach, apart by more than two objects' widths
    u.distractors[0].set_pose(Pose.create_from_pq((ee + torch.tensor([0.0, -0.09, -0.05]))[None]))
    if target_in_reach:
        u.obj.set_pose(Pose.create_from_pq((ee + torch.tensor([0.0, 0.09, -0.05]))[None]))
    u._invalidate()
    action = torch.zeros(10)
    action[9] = grip
    _, _, terminated, _, info = env.step(action)
    wrong = grip > 0 and not target_in_reach
    assert bool(info["wrong_pick"][0]) == wrong and bool(info["fail"][0]) == wrong
    final = plan_info_numpy(info, 1, FINAL_FLAGS)  # what the multi-task env reads as the episode's outcome
    assert bool(final["wrong_pick"][0]) == bool(final["fail"][0]) == wrong
    assert bool(u.holding_obj[0]) == bool(info["success"][0]) == target_in_reach
    assert bool(terminated[0]) == (wrong or target_in_reach)
    _, info = env.reset(seed=3)
    assert not bool(info["wrong_pick"][0]) and not bool(info["fail"][0])


@pytest.mark.slow
@pytest.mark.parametrize("env_id", list(AUX_IDS))
def test_oracle_succeeds(envs, env_id):
    env = envs(env_id)
    eps = _episodes(env)
    rng = np.random.default_rng(1)
    for k, i in enumerate(rng.choice(len(eps), 2, replace=False)):
        res = run_episode(env, eps[int(i)], seed=k)
        assert res["success"], (env_id, eps[int(i)]["id"], res["steps"])
        assert res["ret"] >= 10.0  # the success bonus (dense reward)
        assert res["steps"] < gym.registry[env_id].max_episode_steps
    assert type(make_oracle(env)).__name__ == "AuxOracle"


@pytest.mark.slow
@pytest.mark.parametrize("env_id,held_attr", [("FetchOpenFridge-v0", "holding_fridge"),
                                               ("FetchPick-v0", "holding_obj")])
def test_holding_sensor_is_on_while_anything_is_held(envs, env_id, held_attr):
    """state[:, 6] (the paper's holding sensor: grasping any object) is 1 exactly on the steps the
    ee holds the object or a handle, 0 before the first grasp (and after a release): over one
    oracle episode, a fridge handle in Open Fridge and the object in Pick."""
    env = envs(env_id)
    u = env.unwrapped
    rows = []

    def on_step(env_, obs, info, a):
        held = dict(obj=bool(u.holding_obj[0]), fridge=bool(u.holding_fridge[0]), drawer=bool(u.holding_drawer[0]))
        rows.append((float(u.contract_obs(obs)["state"][0, 6]), bool(getattr(u, held_attr)[0]), held))

    res = run_episode(env, _episodes(env)[0], seed=0, on_step=on_step)
    assert res["success"], (env_id, res["steps"])
    first = next(i for i, (_, h, _) in enumerate(rows) if h)  # the handle (or object) grasped
    assert first > 0 and all(s == 0.0 for s, _, _ in rows[:first])
    for t, (s, _, held) in enumerate(rows):
        assert s == float(any(held.values())), (env_id, t, s, held)
    if held_attr == "holding_fridge":
        assert not any(held["obj"] for _, _, held in rows)  # the sensor was on for the handle alone
        assert any(s == 0.0 for s, _, _ in rows[first:])  # and off again once the oracle lets go


@pytest.mark.slow
def test_open_events_paid_once(envs):
    env = envs("FetchOpenCabinet-v0")
    eps = _episodes(env)
    env.reset(seed=0, options={"episodes": [eps[0]]})
    oracle, opens, grasps = make_oracle(env), 0, 0
    for _ in range(600):
        _, r, term, trunc, info = env.step(oracle.act())
        opens += int(env.unwrapped.record.first_open[0])
        grasps += int(env.unwrapped.record.first_handle_grasp[0])
        if bool(info["success"][0]):
            break
    assert bool(info["success"][0]) and opens == 1 and grasps >= 1


@pytest.mark.slow
def test_open_shaping_follows_opened_once_not_the_joint(envs):
    """Once the drawer has been open, the shaping is the rest term (10 d(ee, rest)) even if the
    drawer closes again, so toggling it across the threshold cannot farm the two terms."""
    env = envs("FetchOpenCabinet-v0")
    u = env.unwrapped
    env.reset(seed=0, options={"episodes": [_episodes(env)[0]]})
    oracle = make_oracle(env)
    while not bool(u.opened[0]):
        env.step(oracle.act())
    u.holding_drawer[:] = False  # let go and shut the drawer
    u.cabinet.set_qpos(torch.zeros(1, 1))
    u.drawer_target[:] = 0.0
    u._apply_joint_targets()
    u._invalidate()
    a = np.zeros(10, dtype=np.float32)
    a[3], a[9] = -1.0, -1.0  # bend the elbow away from rest, grip released
    for _ in range(5):
        _, r, *_ = env.step(a)
        assert not bool(u.receptacle_open()[0]) and not bool(_success(u))
        # the joint term is a potential difference: shutting the drawer is charged once, 10 x 0.45 m
        joint = 10.0 * float(u.dist_delta["joint_open"][0])
        assert float(r[0]) == pytest.approx(10.0 * float(u.dist_delta["ee_rest"][0]) + joint, abs=1e-5)
        assert float(u.dist_delta["ee_rest"][0]) < 0  # moving away from rest is charged


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["FetchPick-v0", "FetchPickFromFridge-v0"])
def test_dropping_the_object_ends_a_pick_episode_as_a_failure(env_id):
    """Under the free release rule (under the default habitat rule a pick task keeps the object)."""
    from mani_skill.utils.structs import Pose

    env = gym.make(env_id, num_envs=1, obs_mode="state", split="eval", force_threshold=None, release_rule="free")
    u = env.unwrapped
    env.reset(seed=0)
    a = np.zeros(10, dtype=np.float32)
    a[4] = 1.0  # move the arm away from rest (joint 4 moves the ee fastest), so holding is no success yet
    for _ in range(100):
        env.step(a)
        if float(torch.linalg.norm(u.ee_pos - u.ee_rest_world())) > 0.25:
            break
    a[:] = 0.0
    a[9] = 1.0
    u.obj.set_pose(Pose.create_from_pq(u.ee_pos.clone() + torch.tensor([[0.0, 0.0, 0.1]])))
    u.obj.set_linear_velocity(torch.zeros(1, 3))
    u._invalidate()
    _, _, term, _, info = env.step(a)
    assert u.holding_obj[0] and not term[0] and not info["fail"][0]
    a[9] = -1.0  # let go
    _, _, term, _, info = env.step(a)
    assert info["fail"][0] and term[0] and not info["success"][0] and info["released"][0]
    env.close()


def _success(u):
    return u.unique_specs[0].success(u.record)[0]


# ---------------------------------------------------------------------------------------------
# bad input: one clear error each

@pytest.mark.slow
def test_category_id_out_of_range():
    for bad in (20, -1, 3.0, True):
        with pytest.raises(ValueError, match="out of range"):
            CP.check_category(bad)
    with pytest.raises(ValueError, match=r"category id 25 out of range.*\[0, 20\)"):
        CP.target_onehot([1, 25])
    with pytest.raises(ValueError, match="category id 20 out of range"):
        gym.make("FetchCategoryPick-v0", num_envs=1, obs_mode="state", split="eval", categories=[3, 20])


@pytest.mark.slow
def test_unknown_task_name():
    with pytest.raises(ValueError, match="unknown aux task 'fly'"):
        A.aux_spec("fly")
    with pytest.raises(ValueError, match="unknown task 'fly'"):
        gym.make("FetchHome-v0", num_envs=1, obs_mode="state", split="eval", task_names=["fly"])
    with pytest.raises(ValueError, match="hosts only"):
        gym.make("FetchCategoryPick-v0", num_envs=1, obs_mode="state", split="eval", task_names=["pick"])


@pytest.mark.slow
def test_category_pick_needs_its_env():
    with pytest.raises(ValueError, match="needs the Category Pick env"):
        gym.make("FetchHome-v0", num_envs=1, obs_mode="state", split="eval", task_names=["category_pick"])


@pytest.mark.slow
def test_category_filter(envs):
    env = gym.make("FetchCategoryPick-v0", num_envs=1, obs_mode="state", split="eval", categories=[4])
    try:
        u = env.unwrapped
        assert {e["category"] for e in u.episodes["category_pick"]} == {4}
        env.reset(seed=0)
        assert u.categories == [4]
    finally:
        env.close()


@pytest.mark.slow
def test_category_pick_rgb(needs_render):
    env = gym.make("FetchCategoryPick-v0", num_envs=1, split="eval")
    try:
        obs, _ = env.reset(seed=0)
        c = env.unwrapped.contract_obs(obs)
        assert c["rgb"].shape == (1, 3, 64, 64) and c["rgb"].dtype == torch.uint8
        assert c["target_onehot"].shape == (1, NUM_CATEGORIES)
        assert float(c["state"][0, :3].abs().sum()) == 0.0
    finally:
        env.close()


def test_gpu_mix_is_hosted_by_the_category_env(monkeypatch):
    """The physx_cuda multi-task path builds one Category Pick env for the category/coordinate mix
    (checked on CPU by intercepting gym.make; the GPU run itself needs a GPU)."""
    from tasks import multitask as MT

    seen = {}

    class Stop(Exception):
        pass

    def fake_make(env_id, **kw):
        seen.update(env_id=env_id, **kw)
        raise Stop

    monkeypatch.setattr(MT.gym, "make", fake_make)
    ids = ["FetchCategoryPick-v0", "FetchCoordinatePick-v0"]
    with pytest.raises(Stop):
        MT.VectorTaskEnv(ids, 2, [0, 1], 2, make_kwargs={i: dict(sim_backend="physx_cuda") for i in ids})
    assert seen["env_id"] == "FetchCategoryPick-v0" and seen["num_envs"] == 4
    assert seen["task_names"] == ["category_pick"] * 2 + ["coordinate_pick"] * 2
    assert seen["max_episode_steps"] == 700
