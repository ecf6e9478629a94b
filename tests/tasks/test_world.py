"""The world env: determinism, contract, suction grasp, bad input, wrappers, GPU topology."""
from __future__ import annotations

import math
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch

from tasks import world as W
from tasks.world import grasp as world_grasp
from tasks.layout import wrap_angle
from tasks.scripted import run_episode
from tasks.observations import (EGO, STATE_DIM, depth_m_to_mm, depth_mm_to_m, obs_shapes, restart_state,
                                to_contract_obs)
from tests.marks import needs_physx_cuda

GRASP_FILE = world_grasp.__file__


@pytest.mark.slow
def test_seeded_reset_determinism(env):
    o1, i1 = env.reset(seed=11)
    u = env.unwrapped
    p1, ep1 = u.obj.pose.p.clone(), u.current_episodes[0]["id"]
    rng = np.random.default_rng(0)
    for _ in range(5):
        env.step(rng.uniform(-1, 1, 10).astype(np.float32))
    o2, i2 = env.reset(seed=11)
    assert u.current_episodes[0]["id"] == ep1
    assert torch.allclose(o1, o2) and torch.allclose(p1, u.obj.pose.p)
    o3, _ = env.reset(seed=12)
    assert not torch.allclose(o1, o3)


@pytest.mark.slow
def test_episode_index_plays_the_fixed_episode_list(env, eval_episodes):
    """options={"episode_index": [i]} starts the i-th episode of the task's ordered list (the
    eval split's cache order), the same one whatever the seed; an index past the list is refused."""
    u = env.unwrapped
    eps = u.episode_list(0)
    assert [e["id"] for e in eps] == [e["id"] for e in eval_episodes.values()]  # "all": the whole split
    for i in (0, 17, len(eps) - 1):
        poses = []
        for seed in (0, 9, None):
            env.reset(seed=seed, options={"episode_index": [i]})
            assert u.current_episodes[0]["id"] == eps[i]["id"]
            assert u.layouts[0].seed == eps[i]["layout"]
            poses.append(torch.cat([u.obj.pose.raw_pose[0], u.agent.robot.pose.raw_pose[0]]))
        # what the episode leaves to chance (the object's yaw, ...) does not follow the reset seed
        assert all(torch.equal(p, poses[0]) for p in poses)
    with pytest.raises(ValueError, match=f"episode_index {len(eps)} is out of range.*{len(eps)} eval episodes"):
        env.reset(options={"episode_index": [len(eps)]})
    with pytest.raises(ValueError, match="not both"):
        env.reset(options={"episode_index": [0], "episodes": [eps[0]]})


@pytest.mark.slow
def test_kinds_restrict_the_episode_list():
    e = gym.make("FetchRearrange-v0", num_envs=1, obs_mode="state", split="eval", force_threshold=None,
                 difficulty="hard", kinds=["closed_fridge"])
    try:
        eps = e.unwrapped.episode_list(0)
        assert eps and {ep["kind"] for ep in eps} == {"closed_fridge"}
    finally:
        e.close()


@pytest.mark.slow
def test_obs_info_contract(env):
    obs, info = env.reset(seed=3)
    assert env.action_space.shape == (10,)
    c = to_contract_obs(obs)
    assert c["state"].shape == (1, STATE_DIM) and c["task_onehot"].shape == (1, 1)
    assert env.unwrapped.contract_obs(obs)["state"].shape == (1, STATE_DIM)
    assert obs_shapes("depth", 6, 32) == {"state": (20,), "task_onehot": (6,), "depth": (1, 32, 32)}
    for k in ("success", "plan_receptacle", "plan_picked", "plan_opened", "plan_holding", "plan_stage", "ee_at_rest"):
        assert info[k].shape == (1,), k
    assert info["ee_at_rest"].all()  # every episode starts with the arm at rest
    u = env.unwrapped
    # state layout: ee->object-start, ee->goal in the robot's base frame (the default); holding;
    # ee->rest; arm; egomotion
    s = c["state"][0]
    yaw = float(u.robot_qpos[0, 2])
    assert torch.allclose(s[0:3], _rotate_into(yaw, u.obj_start[0] - u.ee_pos[0]), atol=1e-4)
    assert torch.allclose(s[3:6], _rotate_into(yaw, u.goal_pos[0] - u.ee_pos[0]), atol=1e-4)
    assert s[6] == 0.0
    assert torch.allclose(s[10:17], torch.tensor(u.rest_pose.arm), atol=0.02)
    assert torch.allclose(s[17:20], torch.zeros(3), atol=1e-3)
    assert torch.linalg.norm(s[7:10]) < 0.02  # ee at rest at the start (each rest pose's ee_base is measured)
    obs, r, term, trunc, info = env.step(np.zeros(10, dtype=np.float32))
    assert torch.isfinite(r).all() and info["plan_stage"].dtype == torch.long


def _rotate_into(yaw, v):
    c, s = math.cos(yaw), math.sin(yaw)
    return torch.tensor([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])


@pytest.mark.slow
def test_target_frame_base_turns_with_the_robot():
    e = gym.make("FetchRearrange-v0", num_envs=1, obs_mode="state", split="eval", force_threshold=None,
                 target_frame="base")
    try:
        e.reset(seed=5)
        turn = np.zeros(10, dtype=np.float32)
        turn[8] = 1.0  # base yaw
        for _ in range(8):
            obs, *_ = e.step(turn)
        u = e.unwrapped
        s = to_contract_obs(obs)["state"][0]
        yaw, yaw0 = float(u.robot_qpos[0, 2]), float(u.base_start[0, 2])
        assert abs(wrap_angle(torch.tensor(yaw - yaw0))) > 0.3  # the robot really turned
        for sl, target in ((slice(0, 3), u.obj_start[0]), (slice(3, 6), u.goal_pos[0])):
            v = target - u.ee_pos[0]
            assert torch.allclose(s[sl], _rotate_into(yaw, v), atol=1e-4)
            assert not torch.allclose(s[sl], _rotate_into(yaw0, v), atol=1e-2)
        assert abs(float(s[19]) - float(wrap_angle(torch.tensor(yaw - yaw0)))) < 1e-4
    finally:
        e.close()
    with pytest.raises(ValueError, match="unknown target_frame 'hand'"):
        gym.make("FetchRearrange-v0", target_frame="hand")


@pytest.mark.slow
def test_built_scene_keeps_its_layout_and_object():
    """Without reconfiguration (as on GPU) episodes come from the built layout with the built
    object's category: the episode's placement was checked for that object's size."""
    e = gym.make("FetchRearrange-v0", num_envs=1, obs_mode="state", split="train", force_threshold=None,
                 reconfiguration_freq=0)
    try:
        e.reset(seed=0)
        u = e.unwrapped
        built = (u.layouts[0].seed, u.categories[0])
        seen = set()
        for s in range(1, 9):
            e.reset(seed=s)
            ep = u.current_episodes[0]
            assert (ep["layout"], ep["category"]) == built
            seen.add(ep["id"])
        assert len(seen) > 2  # still several episodes
    finally:
        e.close()


def _put_object_at_ee(u, offset=(0.0, 0.0, 0.1)):
    """Teleports the object next to the ee: by default just above the gripper (below it the object
    can hit the fingers and be knocked out of grasp range during the step)."""
    from mani_skill.utils.structs import Pose

    p = u.ee_pos.clone() + torch.tensor([offset])
    u.obj.set_pose(Pose.create_from_pq(p))
    u.obj.set_linear_velocity(torch.zeros(1, 3))
    u._invalidate()


@pytest.mark.slow
def test_suction_attach_carry_release(env):
    env.reset(seed=5)
    u = env.unwrapped
    a = np.zeros(10, dtype=np.float32)
    _put_object_at_ee(u, (0.0, 0.0, -0.3))  # too far: no attach
    a[9] = 1.0
    env.step(a)
    assert not u.holding_obj[0]
    _put_object_at_ee(u)
    obs, r, term, trunc, info = env.step(a)
    assert u.holding_obj[0] and info["plan_holding"][0] and info["plan_picked"][0]
    off = u.obj.pose.p - u.ee_pos
    a[0] = 0.5  # pan the arm and drive: the object follows the ee
    a[7] = 0.5
    for _ in range(10):
        env.step(a)
    assert u.holding_obj[0]
    assert torch.linalg.norm(u.obj.pose.p - u.ee_pos) == pytest.approx(torch.linalg.norm(off).item(), abs=0.03)
    a[:] = 0.0
    a[9] = -1.0
    env.step(a)
    assert u.holding_obj[0]  # away from the goal the release is ignored (the habitat rule)
    u.goal_pos[:] = u.obj_pos + torch.tensor([0.0, 0.0, -0.05])  # within the success distance: released
    for _ in range(10):
        obs, r, term, trunc, info = env.step(a)
    assert not u.holding_obj[0] and info["plan_picked"][0]  # picked is sticky
    rel = u.obj.pose.p - u.ee_pos
    a[7] = -0.8  # the base backs off; the released object no longer follows the ee
    for _ in range(10):
        env.step(a)
    assert torch.linalg.norm(u.obj.pose.p - u.ee_pos - rel) > 0.1


def _batched_route(monkeypatch):
    """The grasp update's physx_cuda route on this CPU env: every part computed for every
    sub-scene and masked, instead of skipped where a host read says it applies nowhere."""
    monkeypatch.setattr(W.FetchHomeEnv, "_may_apply", lambda self, mask: True)


@pytest.mark.slow
def test_the_grasp_update_reads_the_host_once_a_step_on_the_gpu_route(env, monkeypatch):
    """On the GPU every host read of a tensor stalls the batch: the grasp update (attach, handle
    drives, the held object's follow) makes one a step, whatever is held. Counted here as the
    reads made from tasks/world/grasp.py itself (ManiSkill's setters make their own)."""
    _batched_route(monkeypatch)
    reads = []

    def counted(name):
        orig = getattr(torch.Tensor, name)

        def wrapper(self, *args, **kwargs):
            if sys._getframe(1).f_code.co_filename == GRASP_FILE:
                reads.append(name)
            return orig(self, *args, **kwargs)
        return wrapper
    for name in ("__bool__", "item", "tolist", "nonzero", "cpu", "numpy"):
        monkeypatch.setattr(torch.Tensor, name, counted(name))
    env.reset(seed=5)
    u = env.unwrapped
    a = np.zeros(10, dtype=np.float32)
    a[9] = 1.0
    for step in range(6):
        if step == 2:
            _put_object_at_ee(u)
        reads.clear()
        env.step(a)
        assert len(reads) == 1, (step, reads)
    assert u.holding_obj[0]


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["FetchOpenFridge-v0", "FetchOpenCabinet-v0", "FetchPick-v0"])
def test_the_gpu_route_of_the_grasp_update_changes_nothing(env_id, monkeypatch):
    """The oracle's episode (a handle drive, or a pick and carry) is bit-identical on the CPU route
    (parts skipped where they apply nowhere) and the GPU route (computed and masked)."""
    def trajectory():
        e = gym.make(env_id, num_envs=1, obs_mode="state")
        rows = []

        def on_step(env, obs, info, action):
            u = env.unwrapped
            rows.append(torch.cat([obs.flatten(), u.fridge_target, u.drawer_target, u.hold_offset.raw_pose[0],
                                   torch.stack([u.holding_obj, u.holding_fridge, u.holding_drawer,
                                                u.grasp_event, u.release_event], 1).float()[0]]))
        res = run_episode(e, seed=1, on_step=on_step)
        e.close()
        assert res["success"], env_id
        return torch.stack(rows)

    cpu_route = trajectory()
    _batched_route(monkeypatch)
    assert torch.equal(trajectory(), cpu_route)


@pytest.mark.slow
def test_an_enclosed_object_cannot_be_grasped(env):
    """The gripper passes through the drawer and door panels; an object inside a closed
    receptacle must still be out of its reach."""
    env.reset(seed=5)
    u = env.unwrapped
    a = np.zeros(10, dtype=np.float32)
    a[9] = 1.0
    saved = u.geom.cabinet_box.clone()
    _put_object_at_ee(u)
    u.geom.cabinet_box[0, :2] = u.obj_pos[0, :2]  # a carcass around the object, as if it sat inside
    u.geom.cabinet_box[0, 6] = 3.0
    assert u.obj_enclosed()[0]
    env.step(a)
    assert not u.holding_obj[0]
    env.reset(seed=5)  # the same again outside the carcass: attached
    u.geom.cabinet_box.copy_(saved)
    _put_object_at_ee(u)
    env.step(a)
    assert u.holding_obj[0]


@pytest.mark.slow
def test_objects_in_closed_receptacles_are_enclosed(env, eval_episodes):
    by_kind = {}
    for ep in eval_episodes.values():
        by_kind.setdefault(ep["kind"], []).append(ep)
    u = env.unwrapped
    for kind, eps in sorted(by_kind.items()):
        for ep in eps[:2]:
            _, info = env.reset(seed=0, options={"episodes": [ep]})
            closed = kind in ("closed_fridge", "closed_cabinet")
            assert bool(u.obj_enclosed()[0]) == closed, (kind, ep["id"])
            assert bool(info["receptacle_open"][0]) == (not closed), kind  # open surfaces count as open
    # pulling the drawer out brings its object out of the carcass; opening the door frees a fridge object
    for kind, joint in (("closed_cabinet", "drawer"), ("closed_fridge", "fridge")):
        env.reset(seed=0, options={"episodes": [by_kind[kind][0]]})
        art = u.cabinet if joint == "drawer" else u.fridge
        art.set_qpos(torch.tensor([[0.45 if joint == "drawer" else 1.3]]))
        u._invalidate()
        if joint == "drawer":  # the object rides in the drawer
            from mani_skill.utils.structs import Pose

            p = u.obj.pose.p + 0.45 * u.geom.cabinet_axis
            u.obj.set_pose(Pose.create_from_pq(p, u.obj.pose.q))
            u._invalidate()
        assert not u.obj_enclosed()[0], kind


@pytest.mark.slow
def test_articulations_stay_settled(env, eval_episodes):
    closed_fridge = next(e for e in eval_episodes.values() if e["kind"] == "closed_fridge")
    env.reset(seed=0, options={"episodes": [closed_fridge]})
    u = env.unwrapped
    for _ in range(30):
        env.step(np.zeros(10, dtype=np.float32))
    assert abs(u.fridge_qpos[0].item()) < 1e-3 and abs(u.drawer_qpos[0].item()) < 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["FetchRearrange-v0", "FetchCategoryPick-v0"])
def test_reset_zeroes_each_dynamic_body_once(env_id):
    """The world's velocity reset goes through the merged views (one write per view on GPU, not
    one per sub-scene entity); together with the unmerged robot they hold every dynamic body."""
    e = gym.make(env_id, num_envs=1, obs_mode="state", split="eval", force_threshold=None)
    try:
        e.reset(seed=2)
        u = e.unwrapped
        actors, arts = u.velocity_reset_targets()
        bodies = [id(o) for a in actors for o in a._objs]
        links = [id(o) for a in arts for o in a._objs]
        scene = u.scene
        assert sorted(bodies) == sorted(id(o) for a in scene.actors.values()
                                        if a.px_body_type == "dynamic" for o in a._objs)
        assert sorted(links) == sorted(id(o) for a in scene.articulations.values() for o in a._objs)
        assert len(actors) < len(scene.actors) or len(actors) == 1  # views, not one per entity
        u.obj.set_linear_velocity(torch.tensor([[0.5, 0.0, 0.0]]))
        u.obj.set_angular_velocity(torch.tensor([[0.0, 0.0, 2.0]]))
        u.fridge.set_qvel(torch.tensor([[1.0]]))
        u.agent.robot.set_qvel(torch.ones_like(u.agent.robot.get_qvel()))

        def velocities():
            return (u.obj.linear_velocity, u.obj.angular_velocity, u.fridge.get_qvel(), u.agent.robot.get_qvel())
        assert all(torch.count_nonzero(v) > 0 for v in velocities())
        u._clear_sim_state()  # what a reset runs first (a CPU reset also rebuilds the scene)
        assert all(torch.count_nonzero(v) == 0 for v in velocities())
    finally:
        e.close()


@pytest.mark.slow
def test_close_frees_the_scene():
    import gc
    import weakref

    e = gym.make("FetchPick-v0", num_envs=1, obs_mode="state", split="eval", reconfiguration_freq=0)
    e.reset(seed=0)
    scene = weakref.ref(e.unwrapped.scene)
    e.close()
    gc.collect()
    assert scene() is None


@pytest.mark.slow
def test_bad_input():
    with pytest.raises(TypeError, match="unknown keyword argument.*'colour'"):
        gym.make("FetchRearrange-v0", colour="red")
    with pytest.raises(ValueError, match="unknown split 'val'"):
        gym.make("FetchRearrange-v0", split="val")
    with pytest.raises(ValueError, match="unknown difficulty 'medium'"):
        gym.make("FetchRearrange-v0", difficulty="medium")
    with pytest.raises(ValueError, match="unknown task 'dance'"):
        gym.make("FetchHome-v0", task_names=["dance"])
    with pytest.raises(ValueError, match="unknown obs_mode"):
        gym.make("FetchRearrange-v0", obs_mode="lidar")
    with pytest.raises(ValueError, match="force_threshold"):
        gym.make("FetchRearrange-v0", force_threshold=-1)
    with pytest.raises(ValueError, match="onehot_index"):
        gym.make("FetchRearrange-v0", num_tasks_max=2, onehot_index=2)
    with pytest.raises(TypeError, match="to_contract_obs|unsupported"):
        to_contract_obs("nope")


@pytest.mark.slow
def test_bad_action_shape(env):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must have 10 entries"):
        env.step(np.zeros(13, dtype=np.float32))


@pytest.mark.slow
def test_wrappers():
    from mani_skill.utils.wrappers import CPUGymWrapper
    from mani_skill.vector.wrappers.gymnasium import ManiSkillVectorEnv

    w = CPUGymWrapper(gym.make("FetchRearrange-v0", num_envs=1, obs_mode="state", split="eval"))
    o, _ = w.reset(seed=0)
    assert o.shape == (STATE_DIM + 1,) and w.action_space.shape == (10,)
    o, r, te, tr, info = w.step(w.action_space.sample())
    assert np.isfinite(r)
    w.close()
    v = ManiSkillVectorEnv(gym.make("FetchRearrange-v0", num_envs=1, obs_mode="state", split="eval"), auto_reset=True)
    o, _ = v.reset(seed=0)
    o, r, te, tr, info = v.step(torch.zeros(1, 10))
    assert o.shape == (1, STATE_DIM + 1) and "plan_stage" in info
    v.close()


@pytest.mark.slow
def test_record_episode_wrapper(tmp_path):
    from mani_skill.utils.wrappers import RecordEpisode

    e = RecordEpisode(gym.make("FetchRearrange-v0", num_envs=1, obs_mode="state", split="eval"),
                      output_dir=str(tmp_path), save_video=False, save_trajectory=True)
    e.reset(seed=0)
    for _ in range(3):
        e.step(np.zeros(10, dtype=np.float32))
    e.close()
    assert list(tmp_path.glob("*.h5")) and list(tmp_path.glob("*.json"))


@pytest.mark.slow
@pytest.mark.render
def test_depth_observation(needs_render):
    e = gym.make("FetchRearrange-v0", num_envs=1, obs_mode="depth", camera_size=16, split="eval")
    o, _ = e.reset(seed=0)
    assert o["sensor_data"]["fetch_head"]["depth"].dtype == torch.int16  # millimetres
    c = to_contract_obs(o)
    assert c["depth"].shape == (1, 1, 16, 16) and c["depth"].dtype == torch.float32
    assert 0.0 <= c["depth"].min() and c["depth"].max() < 20.0
    # whole millimetres, so the rollout storage keeps it as int16 without change
    assert torch.equal(depth_mm_to_m(depth_m_to_mm(c["depth"])), c["depth"])
    e.close()


@pytest.mark.slow
@needs_physx_cuda
def test_gpu_batch_topology():
    e = gym.make("FetchHome-v0", num_envs=8, obs_mode="state", sim_backend="physx_cuda", split="train")
    obs, info = e.reset(seed=0)
    u = e.unwrapped
    assert obs.shape == (8, STATE_DIM + 1)
    assert len({lay.seed for lay in u.layouts}) > 1  # sub-scenes differ by layout
    for _ in range(20):
        obs, r, te, tr, info = e.step(torch.zeros(8, 10, device=u.device))
    assert torch.isfinite(r).all()
    closed = torch.tensor([ep["kind"] == "closed_fridge" for ep in u.current_episodes], device=u.device)
    assert (u.fridge_qpos[closed].abs() < 1e-2).all()  # settled: doors do not open by themselves
    # partial reset keeps the other sub-scenes
    p_before = u.obj.pose.p.clone()
    e.reset(options={"env_idx": torch.tensor([0], device=u.device)})
    assert torch.allclose(u.obj.pose.p[1:], p_before[1:], atol=1e-3)
    e.close()


def _dist(a, b) -> float:
    return float(torch.linalg.norm(a - b, dim=-1)[0])


@pytest.mark.slow
@pytest.mark.parametrize("env_id,slack,weight,held_pair", [
    ("FetchRearrange-v0", 0.005, 1.0, lambda u: (u.obj_pos, u.goal_pos)),  # holding: d(obj, goal)
    ("FetchPick-v0", 0.0, 2.0, lambda u: (u.ee_pos, u.ee_rest_world())),  # holding: d(ee, rest)
], ids=["rearrange", "pick"])
def test_dense_reward_terms_by_hand(env_id, slack, weight, held_pair):
    """The terms, recomputed from positions: approach w * d(ee, obj) while not holding, then on the
    attach step w (first pick) + w * d(obj, goal) (Rearrange) or w * d(ee, rest) (Pick) while
    holding; plus the per-step slack (Rearrange only, the reference's +0.005). w = 2 in Pick (the
    appendix), 1 in Rearrange (Habitat's move-objects reward, which the paper's runs used)."""
    e = gym.make(env_id, num_envs=1, obs_mode="state", split="eval", force_threshold=None, reward_mode="dense")
    try:
        e.reset(seed=5)
        u = e.unwrapped
        a = np.zeros(10, dtype=np.float32)
        a[3], a[7] = -1.0, 0.5  # elbow and base move: the ee-object distance changes (> 4 mm)
        before = _dist(u.ee_pos, u.obj_pos)
        _, r, *_ = e.step(a)
        change = before - _dist(u.ee_pos, u.obj_pos)
        assert abs(change) > 1e-3
        assert float(r[0]) == pytest.approx(weight * change + slack, abs=1e-4)

        e.reset(seed=5)  # from rest again (a moving ee can shake the placed object out of reach)
        a[:] = 0.0
        e.step(a)
        a[9] = 1.0  # grip with the object under the ee: the first pick
        before = _dist(*held_pair(u))
        _put_object_at_ee(u)
        _, r, _, _, info = e.step(a)
        change = before - _dist(*held_pair(u))
        assert u.holding_obj[0] and u.first_pick[0]
        success = 10.0 * float(info["success"][0])  # Pick: holding with the arm still near rest
        assert float(r[0]) == pytest.approx(weight + weight * change + success + slack, abs=1e-4)
    finally:
        e.close()


@pytest.mark.slow
@pytest.mark.parametrize("target_frame", ["ee", "start", "base"])
def test_restart_state_is_the_state_of_an_episode_started_there(target_frame):
    """restart_state(s, ego_h) equals the world's own state with the episode start moved to the
    base pose of step h (what a skill taking over at step h saw at its training start)."""
    e = gym.make("FetchRearrange-v0", num_envs=1, obs_mode="state", target_frame=target_frame)
    u = e.unwrapped
    obs, _ = e.reset(seed=2)
    assert torch.equal(restart_state(obs[:, :STATE_DIM], torch.zeros(1, 3), target_frame), obs[:, :STATE_DIM])
    g = torch.Generator().manual_seed(0)
    drive = torch.tensor([0, 0, 0, 0, 0, 0, 0, 1.0, 0.6, 0])  # forward and turning: yaw and position change
    for _ in range(25):
        obs, *_ = e.step(drive + 0.3 * (torch.rand(10, generator=g) * 2 - 1))
    ego_h, base_h = obs[:, EGO].clone(), u.robot_qpos[:, 0:3].clone()
    assert abs(float(ego_h[0, 2])) > 0.3 and float(torch.linalg.norm(ego_h[0, :2])) > 0.1
    for _ in range(15):
        obs, *_ = e.step(drive * -0.5 + 0.3 * (torch.rand(10, generator=g) * 2 - 1))
    rebased = restart_state(obs[:, :STATE_DIM], ego_h, target_frame)
    u.base_start = base_h  # the episode as if started at step h
    expected = u._get_obs_extra({})["state"]
    assert torch.allclose(rebased, expected, atol=1e-5), (rebased - expected).abs().max()
    assert not torch.allclose(rebased[:, EGO], obs[:, EGO], atol=1e-3)
    with pytest.raises(ValueError, match="target_frame"):
        restart_state(obs[:, :STATE_DIM], ego_h, "world")
    e.close()
