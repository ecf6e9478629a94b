"""The world ids as standard gymnasium envs (issue 21): registered in any process of the installed
environment (tasks/registration.py), gymnasium's env checker on every id, and a standard client
loop (AsyncVectorEnv over CPUGymWrapper, forkserver) in a fresh process that never imports tasks."""
from __future__ import annotations

import importlib.metadata
import os
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper

from tasks import registration
from tasks.catalog import MAX_EPISODE_STEPS

ROOT = Path(__file__).resolve().parents[2]
ENTRY_POINT = "tasks.registration:register_gym_envs"
NOT_INSTALLED = ("the installed package predates this checkout's registration: run `make setup` (pip install -e . "
                 "and `python -m tasks.registration --install-startup-hook`)")


def test_pyproject_declares_the_gymnasium_plugin_entry_point():
    eps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"]["gymnasium.envs"]
    assert eps == {"__root__": ENTRY_POINT}


def test_the_installed_environment_has_the_entry_point():
    found = {ep.value for ep in importlib.metadata.entry_points(group="gymnasium.envs")}
    assert ENTRY_POINT in found, NOT_INSTALLED
    assert importlib.metadata.entry_points(group="gymnasium.envs", value=ENTRY_POINT)[0].load() \
        is registration.register_gym_envs


def test_registered_specs_match_maniskills_and_name_importable_entry_points():
    from mani_skill.utils.registration import REGISTERED_ENVS

    for env_id, steps in MAX_EPISODE_STEPS.items():
        spec = gym.spec(env_id)
        assert spec.max_episode_steps == steps == REGISTERED_ENVS[env_id].max_episode_steps
        assert spec.entry_point.func is registration.make_env and spec.entry_point.keywords == {"env_id": env_id}
        assert [w.entry_point for w in spec.additional_wrappers] == ["mani_skill.utils.registration:TimeLimitWrapper"]


def _fresh(code: str, timeout: float) -> subprocess.CompletedProcess:
    """`code` in a new interpreter of this environment, the checkout first on the path."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env=env)


@pytest.mark.slow
def test_a_fresh_process_knows_the_ids_after_importing_gymnasium_alone():
    r = _fresh("""
        import sys
        import gymnasium as gym
        assert all(not m.startswith("tasks.") or m in ("tasks.catalog", "tasks.registration") for m in sys.modules)
        print(gym.spec("FetchPick-v0").max_episode_steps, gym.spec("FetchMultiTask-v0").entry_point)
        """, timeout=120)
    assert r.returncode == 0, f"{NOT_INSTALLED}\n{r.stderr[-2000:]}"
    assert r.stdout.split() == ["700", "tasks.multitask:_make_from_gym"]


@pytest.mark.slow
def test_the_startup_hook_line_survives_a_removed_package(tmp_path):
    """The .pth line of a stale hook (package uninstalled) is silent."""
    r = subprocess.run([sys.executable, "-S", "-c", registration.HOOK_LINE], capture_output=True, text=True,
                       cwd=tmp_path, env={"PATH": os.environ.get("PATH", "")})
    assert r.returncode == 0 and r.stderr == ""
    assert registration.main(["--install-startup-hook", str(tmp_path)]) == 0
    assert (tmp_path / registration.HOOK_FILE).read_text() == registration.HOOK_LINE


@pytest.mark.slow
@pytest.mark.parametrize("env_id", sorted(MAX_EPISODE_STEPS))
def test_gymnasiums_env_checker_passes(env_id):
    """check_env on the CPUGymWrapper env. Its render and close checks re-create the env from
    `env.spec`, which gymnasium cannot do for any CPUGymWrapper env (ManiSkill's TimeLimitWrapper
    and CPUGymWrapper record no constructor args; stock PickCube-v1 raises the same): those two
    are skipped, and closing twice is checked here."""
    env = CPUGymWrapper(gym.make(env_id, obs_mode="state", force_threshold=None))
    check_env(env, skip_render_check=True, skip_close_check=True)
    env.reset(seed=3)
    first = env.unwrapped.np_random.random()
    env.reset(seed=3)
    assert env.unwrapped.np_random.random() == first
    env.close()
    env.close()


CLIENT_LOOP = """
    import multiprocessing, sys
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401
    import numpy as np
    from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper

    multiprocessing.set_forkserver_preload(["gymnasium", "mani_skill.envs"])
    assert "tasks.world_envs" not in sys.modules  # the ids are known without the world (AsyncVectorEnv builds one)
    kwargs = dict(obs_mode="state", control_mode="pd_joint_delta_pos", render_mode=None, sim_backend="physx_cpu",
                  reconfiguration_freq=1)
    for env_id in sys.argv[1:]:
        envs = gym.vector.AsyncVectorEnv([lambda: CPUGymWrapper(gym.make(env_id, **kwargs))] * 2, context="forkserver")
        envs.action_space.seed(0)
        obs, info = envs.reset(seed=0)
        shape, ends = obs.shape, 0
        for _ in range(STEPS):
            obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
            assert obs.shape == shape and np.isfinite(obs).all() and np.isfinite(rew).all(), env_id
            assert "success" in info and info["success"].shape == (2,), env_id
            ends += int((term | trunc).sum())
        envs.close()
        print(env_id, envs.single_action_space.shape[0], shape[1], ends, flush=True)
    """


@pytest.mark.slow
def test_a_standard_client_loop_runs_every_id_in_a_fresh_process():
    """AsyncVectorEnv (forkserver) over CPUGymWrapper, ManiSkill's standard kwargs, 2 envs x 100
    random steps per id, in a process that imports gymnasium and mani_skill only. Slow: 27 env
    builds (AsyncVectorEnv builds one in the parent and one per worker)."""
    ids = sorted(MAX_EPISODE_STEPS)
    code = textwrap.dedent(CLIENT_LOOP).replace("STEPS", "100")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    r = subprocess.run([sys.executable, "-c", code, *ids], capture_output=True, text=True, timeout=900, cwd=ROOT,
                       env=env)
    assert r.returncode == 0, f"{NOT_INSTALLED}?\n{r.stderr[-3000:]}"
    rows = [line.split() for line in r.stdout.splitlines()]
    assert [row[0] for row in rows] == ids
    assert all(row[1] == "13" for row in rows)  # Fetch's pd_joint_delta_pos layout
