"""The world's rules of the setup the paper's numbers came from (docs/fidelity.md): the release
rule, the clamped arm step, the ee-frame target vectors (an option) and the Open tasks' reward. Each test is a
probe that fails on the world before these rules (free release, unclamped 0.1 rad targets, start
frame, no joint shaping)."""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import sapien
import torch

import tasks.world_envs  # noqa: F401  (registers the env ids)
from tasks.aux_tasks import aux_spec
from tasks.observations import to_contract_obs
from tasks.scripted import make_oracle, run_episode
from tasks.world import DRAWER_OPEN_THRESHOLD
from tasks.world.env import DEFAULT_ARM_STEP


def _make(env_id, **kw):
    return gym.make(env_id, num_envs=1, obs_mode="state", split="eval", force_threshold=None, **kw)


def _noisy_grip_episode(env, episode, rng) -> dict:
    """The scripted oracle, with its grip replaced by N(0.5, 0.61) noise once the object is held
    (a learning policy's grip: mean near 0.5, the initial std), until the episode ends."""
    env.reset(options={"episodes": [episode]})
    oracle = make_oracle(env)
    u = env.unwrapped
    held_once = False
    for _ in range(aux_spec("pick").horizon):
        a = oracle.act()
        held_once |= bool(u.holding_obj[0])
        if held_once:
            a[9] = float(rng.normal(0.5, 0.61))
        _, _, term, trunc, info = env.step(a)
        if bool(info["success"][0]) or bool(term[0]) or bool(trunc[0]):
            return dict(success=bool(info["success"][0]), released=bool(info["released"][0]), held=held_once)
    raise AssertionError("the episode did not end at its horizon")


@pytest.mark.slow
def test_a_noisy_grip_keeps_the_pick_under_the_habitat_release_rule():
    rng = np.random.default_rng(0)
    e = _make("FetchPick-v0")
    try:
        eps = e.unwrapped.episode_list(0)[:4]
        outcomes = [_noisy_grip_episode(e, ep, rng) for ep in eps]
    finally:
        e.close()
    assert all(o["held"] for o in outcomes)
    assert [o["success"] for o in outcomes] == [True] * 4


@pytest.mark.slow
def test_the_free_release_rule_drops_the_pick_on_a_negative_grip():
    """The old rule, kept as world.release_rule=free: the noisy grip releases and Pick fails."""
    rng = np.random.default_rng(0)
    e = _make("FetchPick-v0", release_rule="free")
    try:
        o = _noisy_grip_episode(e, e.unwrapped.episode_list(0)[0], rng)
    finally:
        e.close()
    assert o["held"] and o["released"] and not o["success"]


@pytest.mark.slow
def test_place_releases_only_within_the_success_distance_of_its_goal():
    e = _make("FetchPlace-v0")
    try:
        e.reset(seed=1)
        u = e.unwrapped
        assert bool(u.holding_obj[0])
        far = float(torch.linalg.norm(u.obj_pos - u.goal_pos, dim=1)[0])
        assert far > 1.0  # spawned >= 3 m from the goal
        a = np.zeros(10, dtype=np.float32)
        a[9] = -1.0
        _, _, _, _, info = e.step(a)
        assert bool(u.holding_obj[0]) and not bool(info["released"][0])  # far from the goal: kept
        assert bool(u.release_blocked()[0])
        # the same grip once the object is within the success distance of the goal: released
        u.goal_pos[:] = u.obj_pos + torch.tensor([0.05, 0.0, 0.0])
        e.step(a)
        assert not bool(u.holding_obj[0])
    finally:
        e.close()


@pytest.mark.slow
def test_handles_stay_releasable():
    e = _make("FetchOpenCabinet-v0")
    try:
        e.reset(seed=2)
        u = e.unwrapped
        u.holding_drawer[:] = True
        a = np.zeros(10, dtype=np.float32)
        a[9] = -1.0
        e.step(a)
        assert not bool(u.holding_drawer[0])
    finally:
        e.close()


def _joint(u, name):
    return [j.name for j in u.agent.robot.active_joints].index(name)


@pytest.mark.slow
def test_arm_target_is_clamped_to_the_joint_limits():
    """10 steps of +1 on shoulder_lift next to its upper limit, then one of -1: the joint moves back
    on that step. Unclamped, the target would sit 10 steps past the limit and -1 would move nothing."""
    e = _make("FetchRearrange-v0", rest_pose="tucked")  # its shoulder lift rests 0.12 rad below the limit
    try:
        e.reset(seed=4)
        u = e.unwrapped
        j = _joint(u, "shoulder_lift_joint")
        hi = float(u.agent.robot.get_qlimits()[0, j, 1])
        arm = u.agent.controller.controllers["arm"]
        up = np.zeros(10, dtype=np.float32)
        up[1] = 1.0
        for _ in range(10):
            e.step(up)
        k = list(u.arm_idx.cpu().numpy()).index(j)
        assert float(arm._target_qpos[0, k]) == pytest.approx(hi)  # at the limit, not past it
        q_up = float(u.robot_qpos[0, j])
        e.step(-up)
        assert float(arm._target_qpos[0, k]) == pytest.approx(hi - DEFAULT_ARM_STEP, abs=1e-5)
        q_next = float(u.robot_qpos[0, j])
        assert q_next < q_up - 0.002  # moving down on the very next step
        for _ in range(3):
            e.step(-up)
        assert float(u.robot_qpos[0, j]) < q_next - 0.05  # and following the target on
    finally:
        e.close()


@pytest.mark.slow
@pytest.mark.parametrize("arm_step", [0.025, 0.1])
def test_arm_step_scales_the_arm_action(arm_step):
    e = _make("FetchRearrange-v0", arm_step=arm_step)
    try:
        e.reset(seed=4)
        u = e.unwrapped
        arm = u.agent.controller.controllers["arm"]
        before = arm._target_qpos[0].clone()
        a = np.zeros(10, dtype=np.float32)
        a[0] = 1.0  # shoulder pan, far from its limits at rest
        e.step(a)
        assert float(arm._target_qpos[0, 0] - before[0]) == pytest.approx(arm_step, abs=1e-5)
    finally:
        e.close()
    with pytest.raises(ValueError, match="arm_step"):
        _make("FetchRearrange-v0", arm_step=0.2)


@pytest.mark.slow
def test_ee_target_vectors_are_in_the_current_ee_frame():
    e = _make("FetchPick-v0", target_frame="ee")
    try:
        e.reset(seed=3)
        rng = np.random.default_rng(1)
        for _ in range(5):
            obs, *_ = e.step(rng.uniform(-1, 1, 10).astype(np.float32))
        u = e.unwrapped
        state = to_contract_obs(obs)["state"][0].numpy()
        ee = u.agent.tcp.pose
        inv = sapien.Pose(ee.p[0].numpy(), ee.q[0].numpy()).inv()
        assert np.allclose(state[0:3], (inv * sapien.Pose(u.obj_start[0].numpy())).p, atol=1e-5)
        assert np.allclose(state[3:6], (inv * sapien.Pose(u.goal_pos[0].numpy())).p, atol=1e-5)
    finally:
        e.close()


@pytest.mark.slow
def test_open_joint_shaping_pays_ten_times_the_joint_progress():
    """The oracle's Open Cabinet episode under both open rewards: the same actions and states (the
    reward changes nothing else), and the returns differ by 10 x the drawer's way to its threshold
    (the drawer starts closed), in the normalized units (/ 10) the env returns."""
    returns = {}
    for open_reward in ("reference", "paper"):
        e = _make("FetchOpenCabinet-v0", open_reward=open_reward)
        try:
            ep = e.unwrapped.episode_list(0)[0]
            assert ep["drawer_qpos"] == 0.0
            r = run_episode(e, ep, max_steps=600)
            assert r["success"]
            returns[open_reward] = r["ret"]
        finally:
            e.close()
    assert returns["reference"] - returns["paper"] == pytest.approx(10.0 * DRAWER_OPEN_THRESHOLD / 10.0, abs=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("open_grasp_rule", ["first_grasp", "any_grasp"])
def test_a_wrong_grasp_ends_an_open_task_with_a_penalty(open_grasp_rule):
    e = _make("FetchOpenFridge-v0", open_grasp_rule=open_grasp_rule)
    try:
        e.reset(seed=5)
        u = e.unwrapped
        spec = aux_spec("open_fridge")
        assert not bool(spec.wrong_grasp(u.record)[0])
        u.holding_drawer[:] = True  # the other receptacle's handle, held after some earlier grasp
        assert bool(u.evaluate()["fail"][0]) == (open_grasp_rule == "any_grasp")
        u.first_grasp[:] = True  # as the episode's first grasp: wrong under either rule
        u._fill_record()
        info = u.evaluate()
        assert bool(info["fail"][0]) and bool(info["wrong_pick"][0])
        for n in u.dist_delta:
            u.dist_delta[n].zero_()
        assert float(spec.reward(u.record, info["success"])[0]) == pytest.approx(-5.0)
    finally:
        e.close()
    e = _make("FetchOpenFridge-v0", open_reward="paper", open_grasp_rule=open_grasp_rule)
    try:
        e.reset(seed=5)
        e.unwrapped.holding_drawer[:] = True
        e.unwrapped.first_grasp[:] = True
        e.unwrapped._fill_record()
        assert not bool(e.unwrapped.evaluate()["fail"][0])
    finally:
        e.close()


def _first_grasps_of_the_oracle(env) -> tuple:
    """The steps of an Open Cabinet oracle episode whose record says "first grasp", and the first step
    that left the drawer's handle held."""
    env.reset(seed=3)
    u = env.unwrapped if hasattr(env, "unwrapped") else env
    oracle = make_oracle(env)
    firsts, held = [], None
    for t in range(aux_spec("open_cabinet").horizon):
        _, _, term, trunc, info = env.step(oracle.act())
        if bool(u.record.first_grasp[0]):
            firsts.append(t)
        if held is None and bool(u.holding_drawer[0]):
            held = t
        if bool(info["success"][0]) or bool(term[0]) or bool(trunc[0]):
            assert bool(info["success"][0])
            return firsts, held
    raise AssertionError("the oracle did not finish")


@pytest.mark.slow
def test_each_backend_marks_the_episodes_first_grasp_once():
    from tasks.kinematic.env import KinematicHomeEnv

    physx = _make("FetchOpenCabinet-v0")
    try:
        firsts, held = _first_grasps_of_the_oracle(physx)
    finally:
        physx.close()
    assert held is not None and firsts == [held]
    twin = KinematicHomeEnv(num_envs=1, task_names=["open_cabinet"], split="eval", force_threshold=None)
    firsts, held = _first_grasps_of_the_oracle(twin)
    assert held is not None and firsts == [held]


def test_an_unknown_open_grasp_rule_is_refused_by_name():
    with pytest.raises(ValueError, match="unknown open_grasp_rule 'last'.*'first_grasp', 'any_grasp'"):
        _make("FetchOpenFridge-v0", open_grasp_rule="last")


@pytest.mark.slow
@pytest.mark.parametrize("rest_pose", ["tucked", "forward"])
def test_episodes_start_at_the_rest_pose_whose_ee_pose_is_measured(rest_pose):
    """The rest pose's stated ee pose in the base frame is the simulator's, each episode starts
    there with nothing touching the robot (the forward arm's spawn turned clear where needed), and
    Place starts with the object in the gripper."""
    from scipy.spatial.transform import Rotation

    from tasks import episodes
    from tasks.world.robot import REST_POSES

    rest = REST_POSES[rest_pose]
    for env_id in ("FetchPickFromFridge-v0", "FetchPlace-v0"):
        e = _make(env_id, rest_pose=rest_pose)
        u = e.unwrapped
        try:
            listed = u.episode_list(0)
            lay = u.layouts[0]
            turned = [k for k, ep in enumerate(listed) if ep["layout"] == lay.seed
                      and episodes.spawn_for_reach(lay, ep["spawn"], rest.reach, ep["fridge_qpos"]) != ep["spawn"]]
            for k in [0, 3] + turned[:1]:
                _, info = e.reset(options={"episode_index": [k]})
                _, _, _, _, info = e.step(np.zeros(10, dtype=np.float32))
                base = u.base_pose[0].double()
                yaw = float(base[2])
                d = u.ee_pos[0].double() - torch.tensor([float(base[0]), float(base[1]), 0.0], dtype=torch.float64)
                c, s = math.cos(yaw), math.sin(yaw)
                ee_base = [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]]
                assert np.allclose([float(v) for v in ee_base], rest.ee_base, atol=3e-3), (env_id, k)
                q = u.ee_pose().q[0].double().numpy()
                q_base = Rotation.from_euler("z", -yaw) * Rotation.from_quat([q[1], q[2], q[3], q[0]])
                stated = Rotation.from_quat([*rest.ee_quat_base[1:], rest.ee_quat_base[0]])
                assert (q_base * stated.inv()).magnitude() < 0.01, (env_id, k)
                assert torch.allclose(u.agent.robot.get_qpos()[0, u.arm_idx], torch.tensor(rest.arm), atol=0.01)
                assert bool(info["ee_at_rest"][0])
                if rest_pose == "forward":  # the arm starts clear (tucked rests its gripper at 9-14 N)
                    assert float(u._contact_force_max()[0]) == 0.0, (env_id, k)
                assert bool(u.holding_obj[0]) == (env_id == "FetchPlace-v0")
        finally:
            e.close()


@pytest.mark.slow
@pytest.mark.parametrize("env_id,difficulty", [("FetchRearrange-v0", "hard"), ("FetchPickFromFridge-v0", "all"),
                                               ("FetchOpenFridge-v0", "all"), ("FetchPlace-v0", "all")])
def test_the_oracle_solves_the_forward_rest_pose(env_id, difficulty):
    """The fridge is where an arm held ahead gets in the way (its frame and open door): the oracle
    stands off from its handle and carries the arm tucked to and from it (measured on 50 eval
    episodes per task: docs/fidelity.md, row 4)."""
    e = _make(env_id, rest_pose="forward", difficulty=difficulty)
    try:
        eps = e.unwrapped.episode_list(0)[:4]
        missed = [ep["id"] for ep in eps if not run_episode(e, ep, seed=0)["success"]]
        # Rearrange hard: 48 of 50 (its episode 7, among these four, is one of the two misses)
        assert len(missed) <= (1 if env_id == "FetchRearrange-v0" else 0), (env_id, missed)
    finally:
        e.close()


def _fold_arm_into_body(env, steps: int = 120):
    """Shoulder lift and elbow at full speed toward the body from the episode's start: the largest
    net contact force on any robot link (N), and where the ee ends."""
    u = env.unwrapped
    env.reset(seed=0)
    names = [link.name for link in u.agent.robot.links]
    a = np.zeros(10, dtype=np.float32)
    a[1] = a[3] = 1.0
    worst = 0.0
    for _ in range(steps):
        env.step(a)
        worst = max(worst, float(u.agent.robot.get_net_contact_forces(names)[0].norm(dim=-1).max()))
    return worst, u.ee_pos[0].clone()


@pytest.mark.slow
def test_the_robot_collides_with_itself_only_where_asked():
    """The reference's Fetch has no self-collision (fidelity row 8): folding the arm into the body
    presses a link against the robot (hundreds of newtons) only with self_collision=True; without it
    the same actions meet no contact, and the arm ends where the body had stopped it."""
    forces, ends = {}, {}
    for on in (True, False):
        e = _make("FetchPick-v0", self_collision=on)
        try:
            forces[on], ends[on] = _fold_arm_into_body(e)
        finally:
            e.close()
    assert forces[True] > 100.0
    assert forces[False] == 0.0
    assert float(torch.linalg.norm(ends[True] - ends[False])) > 0.05


def test_without_self_collision_only_the_robots_links_share_the_self_collision_bit():
    """Robot links never collide with each other but still with everything else: the group-2 bit
    that filters the pairs is on every robot shape and on no other shape of the scene."""
    from tasks.world.grasp import SELF_COLLISION_BIT

    e = _make("FetchPick-v0")
    try:
        u = e.unwrapped
        robot = {id(b) for link in u.agent.robot.links for b in link._bodies}
        marked = {True: 0, False: 0}
        for entity in u.scene.sub_scenes[0].entities:
            for comp in entity.components:
                if not hasattr(comp, "get_collision_shapes"):
                    continue
                ours = id(comp) in robot
                for shape in comp.get_collision_shapes():
                    has = bool(shape.get_collision_groups()[2] >> SELF_COLLISION_BIT & 1)
                    assert has == ours, (entity.name, has)
                    marked[ours] += 1
        assert marked[True] > 10 and marked[False] > 10  # the robot's shapes and the scene's were both seen
    finally:
        e.close()


def test_self_collision_must_be_a_bool():
    with pytest.raises(ValueError, match="self_collision must be True or False, got 'no'"):
        _make("FetchPick-v0", self_collision="no")


def test_an_unknown_rest_pose_is_refused_by_name():
    with pytest.raises(ValueError, match="unknown rest_pose 'up'.*'tucked', 'forward'"):
        _make("FetchPick-v0", rest_pose="up")


def test_the_configs_world_keys_mirror_the_worlds_own():
    """auxdistill/config/schema.py restates the world's choices and defaults (the learner imports no
    world module to validate a config): they must stay the world's."""
    import inspect

    from auxdistill.config import schema
    from tasks import catalog
    from tasks.world import env as world_env
    from tasks.world.robot import MAX_ARM_STEP

    assert schema.TARGET_FRAMES == world_env.TARGET_FRAMES
    assert schema.RELEASE_RULES == world_env.RELEASE_RULES
    assert schema.OPEN_REWARDS == catalog.OPEN_REWARDS
    defaults = inspect.signature(world_env.FetchHomeEnv.__init__).parameters
    cfg = schema.WorldConfig()
    assert schema.REST_POSE_NAMES == catalog.REST_POSE_NAMES
    assert schema.OPEN_GRASP_RULES == catalog.OPEN_GRASP_RULES
    assert schema.FORCE_RULES == catalog.FORCE_RULES
    assert schema.HANDLE_HOLDS == catalog.HANDLE_HOLDS
    assert schema.BASE_MOTIONS == catalog.BASE_MOTIONS
    rules = ("arm_step", "release_rule", "open_reward", "rest_pose", "self_collision", "open_grasp_rule",
             "force_rule", "base_motion", "handle_hold")
    assert tuple(getattr(cfg, k) for k in rules[:-1]) == tuple(defaults[k].default for k in rules[:-1])
    # handle_hold's env default follows the control mode: the catalog's with suction_ctrl (the trainer's)
    assert defaults["handle_hold"].default is None and cfg.handle_hold == catalog.DEFAULT_HANDLE_HOLD
    assert schema.ObsConfig().target_frame == defaults["target_frame"].default
    from tasks.kinematic.env import KinematicHomeEnv

    twin = inspect.signature(KinematicHomeEnv.__init__).parameters  # the twin takes the same rules
    for k in rules + ("target_frame",):
        assert twin[k].default == defaults[k].default, k
    assert schema.LEGACY_WORLD.arm_step == MAX_ARM_STEP  # the old world's step is the controller's range
