"""scripts/closest_approach.py on a real FetchPick-v0 world, with a checkpoint of a tiny toy-env
Pick run (the toy twin has the world's state layout, so its policy runs on the world)."""
from __future__ import annotations

import re
import statistics

import gymnasium as gym
import pytest
import torch

from auxdistill.checkpoint import load_checkpoint, save_checkpoint
from auxdistill.envs.factory import world_kwargs
from auxdistill.evaluate import train_config_of
from tests.script_modules import load_script
from tests.trainer.conftest import make_runner, tiny_cfg

closest_approach = load_script("closest_approach")

EPISODE = re.compile(r"episode (\d+): start ([\d.]+) m, closest ([\d.]+) m, picked (True|False), (\d+) steps")


@pytest.fixture(scope="module")
def pick_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("pick_run")
    cfg = tiny_cfg(["experiment=cpu_pick", "scale=smoke", "scale.total_steps=32", "obs.target_frame=base"])
    make_runner(cfg, run_dir).run()
    return run_dir


@pytest.mark.slow
def test_prints_each_episode_and_their_median(pick_run, capsys, monkeypatch):
    made = []
    real_make = gym.make

    def spy(env_id, **kwargs):
        made.append((env_id, kwargs))
        return real_make(env_id, **kwargs)

    monkeypatch.setattr(gym, "make", spy)
    assert closest_approach.main([str(pick_run), "--episodes", "2", "--seed", "5"]) == 0
    out = capsys.readouterr().out
    world = train_config_of(load_checkpoint(pick_run)).world
    assert made == [("FetchPick-v0", {"num_tasks_max": made[0][1]["num_tasks_max"], "onehot_index": 0,
                                      "split": "eval", "target_frame": "base", **world_kwargs(world)})]
    assert made[0][1]["rest_pose"] == world.rest_pose  # the world it was trained in
    rows = [EPISODE.fullmatch(line) for line in out.splitlines() if line.startswith("episode")]
    assert len(rows) == 2 and all(rows)
    starts = [float(r.group(2)) for r in rows]
    closest = [float(r.group(3)) for r in rows]
    assert all(c <= s for c, s in zip(closest, starts))
    assert f"median closest approach {statistics.median(closest):.2f} m over 2 episodes" in out

    # the printed start is the world's ee-object distance after the seeded reset
    env = real_make("FetchPick-v0", split="eval")
    try:
        for seed, start in zip((5, 6), starts):
            env.reset(seed=seed)
            assert closest_approach.ee_object_distance(env.unwrapped) == pytest.approx(start, abs=0.006)
    finally:
        env.close()


@pytest.mark.slow
def test_episode_is_deterministic_and_closest_is_a_minimum(pick_run):
    from auxdistill.evaluate import policy_from_checkpoint
    from tasks.observations import obs_shapes

    ck = load_checkpoint(pick_run)
    cfg = train_config_of(ck)
    model = policy_from_checkpoint(ck, cfg, obs_shapes("state", cfg.task.max_tasks, cfg.obs.camera_size), "cpu")
    env = gym.make("FetchPick-v0", num_tasks_max=cfg.task.max_tasks, split="eval", target_frame="base")
    try:
        a = closest_approach.run_episode(model, env, seed=3)
        b = closest_approach.run_episode(model, env, seed=3)
        sampled = closest_approach.run_episode(model, env, seed=3, gen=torch.Generator().manual_seed(0))
    finally:
        env.close()
    assert a == b
    assert 0.0 <= a.closest <= a.start and a.steps >= 1
    assert sampled.start == a.start and sampled != a  # same episode, other actions


def test_non_state_checkpoint_is_refused(pick_run, tmp_path, capsys):
    ck = load_checkpoint(pick_run)
    ck["config"]["obs"]["mode"] = "depth"
    save_checkpoint(tmp_path / "depth.pt", ck)
    with pytest.raises(SystemExit) as exc:
        closest_approach.main([str(tmp_path / "depth.pt")])
    assert exc.value.code == 2
    assert "obs.mode='depth'" in capsys.readouterr().err


def test_zero_episodes_is_refused(pick_run, capsys):
    with pytest.raises(SystemExit) as exc:
        closest_approach.main([str(pick_run), "--episodes", "0"])
    assert exc.value.code == 2 and "--episodes must be >= 1" in capsys.readouterr().err


def test_a_missing_checkpoint_is_one_line(tmp_path, capsys):
    assert closest_approach.main([str(tmp_path / "no_run")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("checkpoint error:") and err.count("\n") == 1
