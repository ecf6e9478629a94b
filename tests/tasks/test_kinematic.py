"""The kinematic twin (tasks/kinematic/): the same world as FetchHomeEnv (start states against
physx_cpu, the task specs' info), its physics rules (base response, walls, arm limits, blocked arm
steps, the base pressing the arm into a box as a force event, drops, the drawer), determinism,
its errors, the multi-task contract through make_multitask_env(sim_backend="kinematic"), the
scripted oracle on it and a training smoke run."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch

import tasks.world_envs  # noqa: F401  (registers the env ids)
from tasks.catalog import TARGET_FRAMES, TASK_HORIZONS
from tasks.kinematic import geometry
from tasks.kinematic.env import (ARM_BLOCK_FORCE, ARM_PRESS_STEPS, ARM_SPHERES, BASE_RADIUS, DEFAULT_ARM_STEP,
                                 KinematicHomeEnv)
from tasks.layout import make_layout
from tasks.multitask import make_multitask_env
from tasks.objects import CATEGORIES
from tasks.observations import to_contract_obs
from tasks.scripted import run_episode
from tasks.world.env import DEFAULT_ARM_STEP as PHYSX_ARM_STEP

from tests.tasks.conftest import ROOT

WORLD_TASKS = {"FetchRearrange-v0": "rearrange", "FetchPick-v0": "pick", "FetchPlace-v0": "place",
               "FetchOpenFridge-v0": "open_fridge", "FetchOpenCabinet-v0": "open_cabinet",
               "FetchPickFromFridge-v0": "pick_from_fridge"}
INT_INFO = ("success", "fail", "picked", "opened", "placed", "holding", "plan_receptacle", "plan_picked",
            "plan_opened", "plan_holding", "plan_stage", "ee_at_rest", "receptacle_open", "stage_steps")


def twin(task="rearrange", num_envs=1, **kw) -> KinematicHomeEnv:
    kw.setdefault("split", "eval")
    kw.setdefault("force_threshold", None)
    return KinematicHomeEnv(num_envs=num_envs, task_names=[task], **kw)


def test_twin_defaults_are_the_worlds():
    assert DEFAULT_ARM_STEP == PHYSX_ARM_STEP


# ----------------------------------------------------------------------------------------------
# the same world: episode start against physx_cpu
@pytest.mark.parametrize("env_id", sorted(WORLD_TASKS))
def test_start_state_and_info_equal_physx(env_id):
    worlds = [dict(target_frame=f) for f in (TARGET_FRAMES if env_id == "FetchRearrange-v0" else ("ee",))]
    worlds.append(dict(target_frame="base", rest_pose="forward"))
    for world in worlds:
        px = gym.make(env_id, num_envs=1, obs_mode="state", split="eval", force_threshold=None, **world)
        tw = twin(WORLD_TASKS[env_id], **world)
        try:
            listed = tw.episode_list(0)
            turned = [k for k, e in enumerate(listed) if tw._with_rest_spawn(e, make_layout(e["layout"])) is not e]
            for k in (0, 1, 7) + tuple(turned[:1]):  # and a spawn turned to clear the forward arm
                obs_p, info_p = px.reset(options={"episode_index": [k]})
                obs_t, info_t = tw.reset(options={"episode_index": [k]})
                sp, st = to_contract_obs(obs_p)["state"], obs_t["state"]
                # the target vectors and ee->rest use the ee: FK against SAPIEN's link pose (~1e-4 m)
                torch.testing.assert_close(st, sp, atol=2e-3, rtol=0)
                torch.testing.assert_close(st[:, 10:17], sp[:, 10:17], atol=1e-6, rtol=0)  # arm joints exactly
                for key in INT_INFO:
                    assert torch.equal(info_t[key].cpu(), info_p[key].cpu()), (env_id, k, key)
                assert tw.current_episodes[0]["id"] == px.unwrapped.current_episodes[0]["id"]
                torch.testing.assert_close(tw.obj_pos, px.unwrapped.obj_pos, atol=2e-3, rtol=0)
                torch.testing.assert_close(tw.goal_pos, px.unwrapped.goal_pos)
        finally:
            px.close()


def test_seeded_reset_draws_physx_episode():
    px = gym.make("FetchPick-v0", num_envs=1, obs_mode="state", split="eval", force_threshold=None)
    tw = twin("pick")
    try:
        for seed in (0, 5, 123):
            px.reset(seed=seed)
            tw.reset(seed=seed)
            assert tw.current_episodes[0]["id"] == px.unwrapped.current_episodes[0]["id"]
            torch.testing.assert_close(tw.obj_pose().q, px.unwrapped.obj.pose.q, atol=1e-5, rtol=0)  # the yaw draw
    finally:
        px.close()


# ----------------------------------------------------------------------------------------------
# physics rules
def _heading_steps(env, action, n):
    out = []
    for _ in range(n):
        q0 = env.base_pose[0].clone()
        env.step(action)
        d = env.base_pose[0, :2] - q0[:2]
        out.append(float(d[0] * math.cos(q0[2]) + d[1] * math.sin(q0[2])))
    return out


def test_base_follows_the_measured_physx_response():
    env = twin("pick")
    env.reset(seed=5)
    a = torch.zeros(10)
    a[7] = 0.5
    steps = _heading_steps(env, a, 30)
    # physx_cpu, FetchRearrange-v0 seed 5, forward 0.5 from rest: 0.00457, 0.01145, ..., 0.02485 m/step
    assert abs(steps[0] - 0.00457) < 3e-4 and abs(steps[1] - 0.01145) < 3e-4
    assert abs(steps[-1] - 0.02485) < 1e-4
    a[7], a[8] = 0.0, 1.0
    yaw0 = float(env.base_pose[0, 2])
    env.step(a)
    assert abs(float(env.base_pose[0, 2]) - yaw0 - 0.075) < 1e-5  # 1.5 rad/s x 0.05 s, at once as on physx


def test_base_stops_at_the_walls():
    env = twin("pick")
    env.reset(seed=5)
    a = torch.zeros(10)
    a[7] = 1.0
    half = env.scene_t.room[0]
    for _ in range(400):
        env.step(a)
        xy = env.base_pose[0, :2]
        assert bool((xy.abs() <= half - BASE_RADIUS + 1e-5).all())
        assert not bool(geometry.base_hits(xy[None], BASE_RADIUS, env.scene_t)[0])
    assert float(env._base_vel.norm()) < 1e-6  # it ended against a piece or a wall


def test_arm_targets_accumulate_and_clamp_at_the_limits():
    env = twin("pick", rest_pose="tucked")  # its shoulder lift rests 0.12 rad below the upper limit
    env.reset(seed=1)
    a = torch.zeros(10)
    a[1] = 1.0  # shoulder lift up
    env.step(a)
    assert abs(float(env.arm_target[0, 1]) - (1.40 + DEFAULT_ARM_STEP)) < 1e-6
    for _ in range(40):
        env.step(a)
    assert float(env.arm_target[0, 1]) == pytest.approx(1.518, abs=1e-6)  # the URDF's upper limit
    assert float(env.robot_qpos[0, env.arm_idx[1]]) <= 1.518 + 1e-6


def test_an_arm_step_blocked_by_a_box_is_no_force_event():
    """The arm's own drives cannot press 30 kN into a piece: the step is not taken, nothing fails."""
    a = torch.zeros(10)
    a[0] = 1.0  # shoulder pan
    free = twin("pick")
    free.reset(seed=1)
    c0 = free._sphere_centres(free._fk(free.robot_qpos))[0, 2]  # the forearm's sphere
    free.step(a)
    c1 = free._sphere_centres(free._fk(free.robot_qpos))[0, 2]
    # a 0.4 m cube on the side the sphere moves to, half the step's travel away from it
    axis = int((c1 - c0).abs().argmax())
    gap = 0.5 * float((c1 - c0)[axis].abs())
    sign = 1.0 if float((c1 - c0)[axis]) > 0 else -1.0
    env = twin("pick", force_threshold=30000.0)
    env.reset(seed=1)
    centre = c0.clone()
    centre[axis] += sign * (ARM_SPHERES[2][2] + 0.2 + gap)
    env.scene_t.box_c[0, 4] = centre
    env.scene_t.box_h[0, 4] = torch.tensor([0.2, 0.2, 0.2])
    env.scene_t.box_cs[0, 4] = torch.tensor([1.0, 0.0])
    r = torch.tensor([ARM_SPHERES[2][2]])
    hits = [bool(geometry.spheres_hit(c[None, None], r, env.scene_t)[0]) for c in (c0, c1)]
    assert hits == [False, True]  # the step would enter it
    q0 = env.robot_qpos[0, env.arm_idx].clone()
    _, _, term, _, info = env.step(a)
    assert torch.equal(env.robot_qpos[0, env.arm_idx], q0)  # blocked
    assert float(info["force"][0]) == 0.0 and not bool(info["fail_force"][0]) and not bool(term[0])


def test_the_base_holding_the_arm_in_a_box_is_a_force_event_after_the_press_steps():
    env = twin("pick", force_threshold=30000.0)
    env.reset(seed=1)
    # a box around the forearm's sphere: no step of the arm or the base gets it out
    c = env._sphere_centres(env._fk(env.robot_qpos))[0, 2]
    env.scene_t.box_c[0, 4] = c
    env.scene_t.box_h[0, 4] = torch.tensor([0.2, 0.2, 0.2])
    q0 = env.robot_qpos[0, env.arm_idx].clone()
    a = torch.zeros(10)
    a[0], a[7] = 1.0, 1.0
    for step in range(1, ARM_PRESS_STEPS + 1):
        _, _, term, _, info = env.step(a)
        assert torch.equal(env.robot_qpos[0, env.arm_idx], q0)
        pressed = step == ARM_PRESS_STEPS
        assert float(info["force"][0]) == (ARM_BLOCK_FORCE if pressed else 0.0), step
        assert bool(info["fail"][0]) == bool(info["fail_force"][0]) == bool(term[0]) == pressed, step


def test_the_gripper_pushes_the_base_back_from_a_box():
    from tasks.kinematic.env import GRIPPER_PUSH_MAX, GRIPPER_SPHERES

    env = twin("pick")
    env.reset(seed=1)
    c = env._sphere_centres(env._fk(env.robot_qpos), GRIPPER_SPHERES)[0, 1]  # the gripper_link sphere
    r = GRIPPER_SPHERES[1][2]
    # a 0.1 m cube whose -x face is 0.02 m inside the sphere: the contact normal is -x, overlap 0.02 m
    env.scene_t.box_c[0, 4] = c + torch.tensor([0.05 + r - 0.02, 0.0, 0.0])
    env.scene_t.box_h[0, 4] = torch.tensor([0.05, 0.05, 0.05])
    env.scene_t.box_cs[0, 4] = torch.tensor([1.0, 0.0])
    xy0 = env.base_pose[0, :2].clone()
    _, _, _, _, info = env.step(torch.zeros(10))
    torch.testing.assert_close(env.base_pose[0, :2] - xy0, torch.tensor([-GRIPPER_PUSH_MAX, 0.0]), atol=1e-5, rtol=0)
    assert float(info["force"][0]) == 0.0  # a push, not a force event


def test_a_released_object_lands_on_the_floor_below_it():
    env = twin("place", release_rule="free")
    env.reset(options={"episode_index": [0]})
    assert bool(env.holding_obj[0])
    a = torch.zeros(10)
    a[9] = -1.0
    _, _, _, _, info = env.step(a)
    assert not bool(env.holding_obj[0]) and bool(info["released"][0] | ~info["fail"][0])
    env.step(a)
    half = CATEGORIES[env.categories[0]].half_height
    assert float(env.obj_pos[0, 2]) == pytest.approx(half, abs=1e-5)  # the spawn is on the open floor
    w, x, y, z = env._obj_q[0].tolist()
    assert x == 0.0 and y == 0.0  # upright


def test_the_drawer_carries_its_object():
    env = twin("open_cabinet")
    env.reset(options={"episode_index": [0]})
    assert env.current_episodes[0]["obj_receptacle"] == "cabinet"
    env.step(torch.zeros(10))  # settles onto the drawer bottom
    p0 = env.obj_pos[0].clone()
    env.drawer_target[0] = 0.3
    env.step(torch.zeros(10))
    assert float(env.drawer_qpos[0]) == pytest.approx(0.3)
    axis = env.geom.cabinet_axis[0]
    torch.testing.assert_close(env.obj_pos[0], p0 + 0.3 * axis, atol=1e-5, rtol=0)


def test_surface_below_takes_the_highest_surface_under_the_object():
    env = twin("pick")
    env.reset(options={"episode_index": [0]})
    lay = env.layouts[0]
    p = lay.pieces["table"]
    top = float(p.size[2])
    pos = torch.tensor([[p.x, p.y, top + 0.3]])
    assert float(geometry.surface_below(pos, pos[:, 2] - 0.05, torch.zeros(1), env.scene_t)[0]) == pytest.approx(top)
    pos = torch.tensor([[p.x, p.y, top - 0.2]])  # under the table top: the floor
    assert float(geometry.surface_below(pos, pos[:, 2] - 0.05, torch.zeros(1), env.scene_t)[0]) == 0.0


# ----------------------------------------------------------------------------------------------
# determinism and errors
def _rollout(env, seed, steps=60):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    out = [obs["state"].clone()]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(torch.as_tensor(rng.uniform(-1, 1, (env.num_envs, 10)), dtype=torch.float32))
        out += [obs["state"].clone(), r.clone()[:, None], info["plan_stage"].float()[:, None]]
    return torch.cat(out, 1)


def test_same_seed_same_trajectory():
    a = _rollout(KinematicHomeEnv(num_envs=3, task_names=["pick", "place", "rearrange"], split="eval"), 11)
    b = _rollout(KinematicHomeEnv(num_envs=3, task_names=["pick", "place", "rearrange"], split="eval"), 11)
    c = _rollout(KinematicHomeEnv(num_envs=3, task_names=["pick", "place", "rearrange"], split="eval"), 12)
    assert torch.equal(a, b)
    assert not torch.equal(a[:, :20], c[:, :20])


def test_bad_inputs_give_one_clear_error():
    for mode in ("rgb", "rgbd", "rgb+depth"):
        with pytest.raises(ValueError, match="the kinematic twin has no colour renderer"):
            twin(obs_mode=mode)
    with pytest.raises(ValueError, match="the kinematic twin has no colour renderer"):
        make_multitask_env(["FetchPick-v0"], 1, sim_backend="kinematic", obs_mode="rgb")
    with pytest.raises(ValueError, match="takes obs_mode"):
        twin(obs_mode="pointcloud")
    with pytest.raises(ValueError, match="sim_backend='bullet' is not one of .*kinematic"):
        make_multitask_env(["FetchPick-v0"], 1, sim_backend="bullet")
    with pytest.raises(ValueError, match="distractor"):
        make_multitask_env(["FetchCategoryPick-v0"], 1, sim_backend="kinematic")
    with pytest.raises(TypeError, match="unknown keyword"):
        twin(camera_fov=1.0)
    env = twin()
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(torch.zeros(10))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be \[1, 10\]"):
        env.step(torch.zeros(1, 9))


def test_config_takes_depth_and_refuses_colour_on_the_twin():
    from auxdistill.config import ConfigError, validate
    from auxdistill.config.store import compose_config

    validate(compose_config(["experiment=cpu_pick", "sim=kinematic"]))
    validate(compose_config(["experiment=cpu_pick", "sim=kinematic", "obs=depth"]))
    for mode in ("rgb", "rgbd"):
        with pytest.raises(ConfigError, match="sim.backend=kinematic has no colour renderer"):
            validate(compose_config(["experiment=cpu_pick", "sim=kinematic", f"obs.mode={mode}"]))


# ----------------------------------------------------------------------------------------------
# the multi-task contract
def test_multitask_env_on_the_twin_steps_and_auto_resets():
    env = make_multitask_env(["FetchPick-v0", "FetchPlace-v0"], 4, sim_backend="kinematic", seed=3)
    obs, info = env.reset()
    assert obs["state"].shape == (8, 20) and obs["task_onehot"].shape == (8, 8)
    assert env.slot_env_ids == ["FetchPick-v0"] * 4 + ["FetchPlace-v0"] * 4
    assert info["plan_holding"].tolist() == [False] * 4 + [True] * 4  # Place starts held
    rng = np.random.default_rng(0)
    ended = torch.zeros(8, dtype=torch.bool)
    for t in range(TASK_HORIZONS["pick"]):
        a = torch.as_tensor(rng.uniform(-1, 1, (8, 10)), dtype=torch.float32)
        obs, r, term, trunc, info = env.step(a)
        for key in ("episode_done", "episode_return", "episode_length", "episode_success", "episode_failed",
                    "final_obs", "task_index", "onehot_index"):
            assert key in info
        done = info["episode_done"]
        if bool(done.any()):
            assert bool((info["episode_length"][done] > 0).all())
            assert torch.equal(info["episode_length"][~done], torch.zeros_like(info["episode_length"][~done]))
            # the returned row is the new episode's first obs: egomotion zero
            assert torch.equal(obs["state"][done, 17:20], torch.zeros_like(obs["state"][done, 17:20]))
        ended |= done
    assert bool(ended.all())  # every slot ended by its horizon (700) at the latest, and went on


# ----------------------------------------------------------------------------------------------
# the scripted oracle on the twin: >= 95 % of each task's first 20 eval episodes
ORACLE_CASES = [("rearrange", "easy"), ("rearrange", "hard"), ("pick", "all"), ("place", "all"),
                ("open_fridge", "all"), ("open_cabinet", "all"), ("pick_from_fridge", "all")]


@pytest.mark.slow
@pytest.mark.parametrize("rest_pose", ["tucked", "forward"])
@pytest.mark.parametrize("task,difficulty", ORACLE_CASES)
def test_oracle_solves_the_twin(task, difficulty, rest_pose):
    env = twin(task, difficulty=difficulty, rest_pose=rest_pose)
    eps = env.episode_list(0)[:20]
    wins = sum(run_episode(env, ep, seed=0, max_steps=TASK_HORIZONS[task])["success"] for ep in eps)
    print(f"oracle on the twin, {rest_pose} rest: {task} ({difficulty}) {wins}/{len(eps)}")
    assert wins >= 19, f"{task} ({difficulty}, {rest_pose}): {wins}/20"


# ----------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_policy_trained_on_the_twin_is_evaluated_on_physx(tmp_path):
    """Training on the twin, then the transfer protocol: auxdistill-eval sim_backend=physx_cpu
    evaluates the same policy in the physx world, into eval_physx_cpu.json beside the run's own."""
    env = {**__import__("os").environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "auxdistill.train", "experiment=cpu_pick", "sim=kinematic", "scale=smoke",
           "scale.total_steps=256", "scale.eval_episodes=1", "scale.eval_every=0", "progress_bar=false",
           "record_rerun=false", f"hydra.run.dir={tmp_path}"]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / "metrics.jsonl").is_file()
    own = (tmp_path / "eval.json").read_text()
    assert json.loads(own)["results"]["eval"]["all"]["episodes"] == 1
    e = subprocess.run([sys.executable, "-m", "auxdistill.evaluate", f"checkpoint={tmp_path}", "split=eval",
                        "episodes=2", "sim_backend=physx_cpu", "num_workers=1"], cwd=ROOT, capture_output=True,
                       text=True, timeout=600, env=env)
    assert e.returncode == 0, e.stderr[-3000:]
    moved = json.loads((tmp_path / "eval_physx_cpu.json").read_text())
    assert moved["results"]["eval"]["all"]["episodes"] == 2
    assert moved["results_deterministic"]["eval"]["all"]["episodes"] == 2
    assert (tmp_path / "eval.json").read_text() == own  # the twin's own evaluation is kept
    bad = subprocess.run([sys.executable, "-m", "auxdistill.evaluate", f"checkpoint={tmp_path}",
                          "sim_backend=bullet"], cwd=ROOT, capture_output=True, text=True, timeout=120, env=env)
    assert bad.returncode == 2 and "sim_backend='bullet' is not one of physx_cpu, physx_cuda, kinematic" in bad.stderr


# ----------------------------------------------------------------------------------------------
# the same actions on both backends: the physx oracle's actions, replayed open loop on the twin
# (env id, episode_index, difficulty), with the default forward rest pose. Measured (2026-12-24) on
# 24 eval episodes with this test's loop (each aux task's first 2-4, Rearrange easy and hard 0-4):
# all 14 aux-task episodes pass the same transitions in the same order,
# the twin's ee within 0.21 m of physx's (mean 0.02-0.05 m); of the Rearrange ones easy 0 and 3 do,
# and hard 2 with the ee 0.39 m off at one point (hard 3: physx's oracle itself only opens). The
# others do not: at the grasp from a table physx's gripper presses on the table's front edge,
# slides down it and pushes the base back, more than the twin's gripper push gives, so the
# replayed pick or the later place misses (with the tucked arm, measured 2026-12-21, easy 0 and 3
# and hard 0 and 2 passed).
REPLAY_CASES = [("FetchPick-v0", 0, "all"), ("FetchPick-v0", 1, "all"), ("FetchPick-v0", 3, "all"),
                ("FetchPlace-v0", 0, "all"), ("FetchPlace-v0", 2, "all"), ("FetchOpenCabinet-v0", 0, "all"),
                ("FetchOpenFridge-v0", 0, "all"), ("FetchPickFromFridge-v0", 0, "all"),
                ("FetchRearrange-v0", 0, "easy"), ("FetchRearrange-v0", 3, "easy")]
EE_MAX, EE_MEAN = 0.25, 0.06  # m, the twin's ee from physx's over the replayed trajectory
FLAGS = ("opened", "picked", "placed", "success")


def _transitions(flags: np.ndarray, start: np.ndarray) -> list:
    """The flags that turn on during the episode, in order (name, first step)."""
    out = []
    for j, name in enumerate(FLAGS):
        on = np.nonzero(flags[:, j])[0]
        if not start[j] and len(on):
            out.append((int(on[0]), name))
    return [n for _, n in sorted(out)]


@pytest.mark.slow
@pytest.mark.parametrize("env_id,k,difficulty", REPLAY_CASES)
def test_physx_oracle_actions_pass_the_same_transitions_on_the_twin(env_id, k, difficulty):
    from tasks.scripted import make_oracle

    px = gym.make(env_id, num_envs=1, obs_mode="state", split="eval", force_threshold=None, difficulty=difficulty)
    try:
        _, info = px.reset(options={"episode_index": [k]})
        start = np.array([bool(info[n][0]) for n in FLAGS])
        oracle, u = make_oracle(px), px.unwrapped
        acts, ee_p, fl_p = [], [], []
        for _ in range(TASK_HORIZONS[WORLD_TASKS[env_id]]):
            a = oracle.act()
            _, _, term, trunc, info = px.step(a)
            acts.append(a)
            ee_p.append(u.ee_pos[0].clone())
            fl_p.append([bool(info[n][0]) for n in FLAGS])
            if bool(info["success"][0]) or bool(term[0]) or bool(trunc[0]):
                break
    finally:
        px.close()
    tw = twin(WORLD_TASKS[env_id], difficulty=difficulty)
    _, info = tw.reset(options={"episode_index": [k]})
    assert [bool(info[n][0]) for n in FLAGS] == start.tolist()
    ee_t, fl_t = [], []
    for a in acts:
        _, _, _, _, info = tw.step(a)
        ee_t.append(tw.ee_pos[0].clone())
        fl_t.append([bool(info[n][0]) for n in FLAGS])
    seq_p, seq_t = _transitions(np.array(fl_p), start), _transitions(np.array(fl_t), start)
    assert seq_p[-1] == "success"
    assert seq_t == seq_p
    err = torch.linalg.norm(torch.stack(ee_t) - torch.stack(ee_p), dim=1)
    print(f"{env_id} #{k} ({difficulty}): {seq_p}, ee from physx max {float(err.max()):.3f} m, "
          f"mean {float(err.mean()):.3f} m")
    assert float(err.max()) < EE_MAX and float(err.mean()) < EE_MEAN
