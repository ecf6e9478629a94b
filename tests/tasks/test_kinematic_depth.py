"""The kinematic twin's depth observations (obs_mode="depth"): the head camera ray-cast from the
twin's own state (tasks/kinematic/env.py), against SAPIEN's render of FetchHomeEnv on the same
seeded episode, through the multi-task contract with its auto-reset, in training, and the modes
the twin refuses."""
from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch

import tasks.world_envs  # noqa: F401  (registers the env ids)
from tasks.kinematic.env import KinematicHomeEnv
from tasks.multitask import make_multitask_env
from tasks.observations import to_contract_obs

from tests.tasks.conftest import ROOT

TOLERANCE = 0.02
# share of pixels within 2 cm of SAPIEN's depth, per rest pose. The forward arm fills about half of
# the head camera's view at rest, where the slab proxies of its curved links are coarsest: measured
# 0.9504-0.9507 (against 0.9998-1.0 tucked; docs/world.md, "The robot").
AGREEMENT = {"tucked": 0.95, "forward": 0.94}
START_CASES = [("FetchPick-v0", "pick", "tucked"), ("FetchOpenFridge-v0", "open_fridge", "tucked"),
               ("FetchOpenCabinet-v0", "open_cabinet", "tucked"),
               ("FetchPickFromFridge-v0", "pick_from_fridge", "tucked"), ("FetchPick-v0", "pick", "forward")]


def depth_twin(task="pick", num_envs=1, camera_size=16, **kw) -> KinematicHomeEnv:
    return KinematicHomeEnv(num_envs=num_envs, task_names=[task], split="eval", force_threshold=None,
                            obs_mode="depth", camera_size=camera_size, **kw)


@pytest.mark.slow
@pytest.mark.parametrize("env_id,task,rest_pose", START_CASES)
def test_twin_depth_at_an_episode_start_equals_sapiens(needs_render, env_id, task, rest_pose):
    """The same seeded episode on physx_cpu (SAPIEN's render, through to_contract_obs) and on the
    twin: the same keys, shapes, dtypes, and AGREEMENT of the pixels within 2 cm."""
    px = gym.make(env_id, num_envs=1, obs_mode="depth", camera_size=64, split="eval", force_threshold=None,
                  rest_pose=rest_pose)
    tw = depth_twin(task, camera_size=64, rest_pose=rest_pose)
    try:
        for seed in (0, 1, 2):
            obs_p, _ = px.reset(seed=seed)
            obs_t, _ = tw.reset(seed=seed)
            assert tw.current_episodes[0]["id"] == px.unwrapped.current_episodes[0]["id"]
            raw = obs_p["sensor_data"]["fetch_head"]["depth"]
            assert raw.dtype == torch.int16 and tuple(raw.shape) == (1, 64, 64, 1)  # what the twin mimics
            ref = to_contract_obs(obs_p)
            assert set(obs_t) == set(ref)
            for k in ref:
                assert obs_t[k].shape == ref[k].shape and obs_t[k].dtype == ref[k].dtype, k
            err = (obs_t["depth"] - ref["depth"]).abs()
            frac = float((err <= TOLERANCE).float().mean())
            exact = float((err == 0).float().mean())
            print(f"{env_id} seed {seed}: {frac:.4f} of the pixels within 2 cm, {exact:.4f} to the millimetre")
            assert frac >= AGREEMENT[rest_pose], (env_id, seed, frac)
    finally:
        px.close()


def test_depth_observation_shape_dtype_units():
    env = depth_twin(num_envs=3, camera_size=24)
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"state", "task_onehot", "depth"}
    d = obs["depth"]
    assert d.shape == (3, 1, 24, 24) and d.dtype == torch.float32
    assert env.observation_space["depth"].shape == (3, 1, 24, 24)
    assert float(d.min()) >= 0.0 and float(d.max()) <= 10.0 and float(d.max()) > 0.5  # metres, the room in view
    assert torch.equal(torch.round(d * 1000) / 1000, d)  # whole millimetres, as the int16 camera gives


def test_partial_reset_renders_its_rows_and_keeps_the_others():
    """reset(env_idx) draws a new layout for those rows (the cached primitives of only those rows
    change) and gives the image a full render would give; the other rows keep theirs."""
    env = depth_twin(num_envs=3, camera_size=16)
    env.reset(seed=0)
    before, _, _, _, _ = env.step(torch.zeros(3, 10))
    before = before["depth"].clone()
    layouts = [lay.seed for lay in env.scene_geom.layouts]
    static = env.scene_geom.static.box_center.clone()
    obs, _ = env.reset(seed=[77], options={"env_idx": [1]})
    assert [lay.seed for lay in env.scene_geom.layouts] == [layouts[0], env.layouts[1].seed, layouts[2]]
    assert [lay.seed for lay in env.scene_geom.layouts] == [lay.seed for lay in env.layouts]
    n = static.shape[1]
    assert torch.equal(env.scene_geom.static.box_center[[0, 2], :n], static[[0, 2]])
    assert torch.equal(obs["depth"][[0, 2]], before[[0, 2]])
    assert not torch.equal(obs["depth"][1], before[1])
    full = env.get_obs(env.get_info())["depth"]  # every row rendered anew from the same state
    assert torch.equal(full, obs["depth"])


def test_scene_geometry_rows_equal_a_fresh_build():
    """The batch filled row by row through resets holds what SceneGeometry.of(its layouts) builds."""
    from tasks.kinematic.primitives import SceneGeometry

    env = depth_twin(num_envs=4, camera_size=16)
    env.reset(seed=3)
    env.reset(seed=[11, 12], options={"env_idx": [0, 3]})
    fresh = SceneGeometry.of(env.layouts)
    args = (env.fridge_qpos, env.drawer_qpos, torch.cat([env.obj_pos, env._obj_q], 1), env._cat_t)
    a, b = env.scene_geom.primitives(*args), fresh.primitives(*args)
    # the same valid boxes in the same order (the batch may carry more padding)
    assert a.box_valid.sum() == b.box_valid.sum()
    for fa, fb in zip(a.fields()[:4], b.fields()[:4]):
        va = [fa[i][a.box_valid[i]] for i in range(4)]
        vb = [fb[i][b.box_valid[i]] for i in range(4)]
        assert all(torch.equal(p, q) for p, q in zip(va, vb))
    for fa, fb in zip(a.fields()[4:], b.fields()[4:]):  # the object's cylinder slot
        assert torch.equal(fa, fb)


def test_multitask_contract_with_depth_on_the_twin_auto_resets():
    env = make_multitask_env(["FetchOpenFridge-v0", "FetchPick-v0"], 2, sim_backend="kinematic", obs_mode="depth",
                             camera_size=16, seed=1, env_kwargs={"max_episode_steps": 6})  # episodes end soon
    assert env.obs_shapes["depth"] == (1, 16, 16)
    obs, _ = env.reset()
    assert obs["depth"].shape == (4, 1, 16, 16) and obs["depth"].dtype == torch.float32
    twin = env.env
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(10):
        a = torch.as_tensor(rng.uniform(-1, 1, (4, 10)), dtype=torch.float32)
        obs, _, _, _, info = env.step(a)
        done = info["episode_done"]
        assert obs["depth"].shape == (4, 1, 16, 16) and info["final_obs"]["depth"].shape == (4, 1, 16, 16)
        if bool(done.any()):
            ends += int(done.sum())
            # the returned rows are the new episodes' first images: what the twin renders of its state now
            twin._render_depth()
            fresh = to_contract_obs({"extra": {"state": obs["state"], "task_onehot": obs["task_onehot"]},
                                     "sensor_data": {"fetch_head": {"depth": twin._depth_mm[..., None]}}})["depth"]
            assert torch.equal(obs["depth"], fresh)
            assert not torch.equal(info["final_obs"]["depth"][done], obs["depth"][done])
            break
    assert ends > 0, "no episode ended"


def test_colour_modes_are_refused():
    for mode in ("rgb", "rgbd", "rgb+depth"):
        with pytest.raises(ValueError, match="the kinematic twin has no colour renderer"):
            KinematicHomeEnv(num_envs=1, obs_mode=mode)
    with pytest.raises(ValueError, match="the kinematic twin has no colour renderer"):
        make_multitask_env(["FetchPick-v0"], 1, sim_backend="kinematic", obs_mode="rgbd")


@pytest.mark.slow
def test_training_smoke_on_the_twin_with_depth(tmp_path):
    cmd = [sys.executable, "-m", "auxdistill.train", "experiment=cpu_pick", "sim=kinematic", "obs=depth",
           "obs.camera_size=16", "scale=smoke", "scale.total_steps=256", "scale.eval_episodes=1",
           "scale.eval_every=0", "progress_bar=false", "record_rerun=false", f"hydra.run.dir={tmp_path}"]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900,
                       env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / "metrics.jsonl").exists() or any(tmp_path.rglob("*.jsonl"))
