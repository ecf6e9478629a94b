"""scripts/episode_endings.py: the contact pairs it names at a force ending (a robot pressing on
itself, with the self-colliding Fetch), how it reads an episode's ending, and its CLI on a real
FetchPick-v0 world with the checkpoint of a tiny toy-env Pick run."""
from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
import torch

from tests.script_modules import load_script
from tests.trainer.conftest import make_runner, tiny_cfg

episode_endings = load_script("episode_endings")

EPISODE = re.compile(r"episode (\d+): (success|released|force|wrong_pick|failed|horizon) after (\d+) steps.*")


def _fold_until_force(self_collision: bool, limit: float = 200.0, steps: int = 120):
    """Shoulder lift and elbow at full speed toward the body, with a low force limit: the step the
    force limit ended the episode (None: it never did) and the spy's pairs."""
    import tasks.world_envs  # noqa: F401  (registers the env ids)

    env = gym.make("FetchPick-v0", num_envs=1, obs_mode="state", split="train", force_threshold=limit,
                   self_collision=self_collision)
    try:
        world = env.unwrapped
        spy = episode_endings.StepSpy(world)
        env.reset(seed=0)
        a = np.zeros(10, dtype=np.float32)
        a[1] = a[3] = 1.0
        for t in range(steps):
            _, _, _, _, info = env.step(a)
            if bool(info["fail_force"][0]):
                return t, spy.pairs, spy.robot_links
        return None, spy.pairs, set()
    finally:
        env.close()


@pytest.mark.slow
def test_a_robot_pressing_on_itself_is_named_and_counts_only_when_self_colliding():
    t, pairs, robot = _fold_until_force(self_collision=True)
    assert t is not None and pairs
    kn, a, b = pairs[0]
    assert a in robot and b in robot and kn > 0.2  # the hardest pair: two robot links, over the 200 N limit
    assert [p[0] for p in pairs] == sorted((p[0] for p in pairs), reverse=True)
    assert all(p[1] in robot or p[2] in robot for p in pairs)  # only what the force limit reads
    t, pairs, _ = _fold_until_force(self_collision=False)
    assert t is None and pairs == []  # the default world: the same folding never meets the limit


@pytest.mark.slow
def test_the_spy_sees_the_oracle_grasp_the_handle_and_pull_the_door_past_the_threshold():
    import tasks.world_envs  # noqa: F401  (registers the env ids)
    from tasks.scripted.rearrange import run_episode

    env = gym.make("FetchOpenFridge-v0", num_envs=1, obs_mode="state", split="train")
    try:
        spy = episode_endings.StepSpy(env.unwrapped)
        phase, fractions = episode_endings.ClosedPhase(), []

        def on_step(env, obs, info, action):
            fractions.append(spy.open_fraction)
            if not spy.open:
                phase.add(spy, bool(action[-1] > 0))  # the oracle acts on one env: a 1-D action
        assert run_episode(env, seed=0, on_step=on_step)["success"]
    finally:
        env.close()
    assert fractions[0] == pytest.approx(0.0, abs=0.01)  # the door starts closed
    assert fractions[-1] >= 1.0 and spy.open  # and ends past the 1.22 rad threshold
    assert phase.held_handle > 20 and phase.closest_handle < 0.15  # pulled it open by the handle
    assert (phase.let_go, phase.pulled_off) == (0, 0)  # in one grasp
    assert 0.5 < phase.progress < 1.0


def test_the_ending_is_read_from_the_finished_episodes_flags():
    def info(**on):
        keys = ("episode_success", "episode_released", "episode_force", "episode_wrong_pick", "episode_failed")
        return {k: torch.tensor([k in on]) for k in keys}

    assert episode_endings.ending_of(info()) == "horizon"
    for how, key in (("success", "episode_success"), ("released", "episode_released"),
                     ("force", "episode_force"), ("wrong_pick", "episode_wrong_pick"), ("failed", "episode_failed")):
        assert episode_endings.ending_of(info(**{key: True})) == how
    # a named cause wins over the failure it is part of; a failure with none is not the horizon
    assert episode_endings.ending_of(info(episode_failed=True, episode_force=True)) == "force"


def test_an_open_tasks_grip_after_opening_is_in_the_episode_line():
    e = episode_endings.Ending("horizon", 600, [], open_steps=40, held_handle=5, grip_on=38, closest_rest=0.214)
    assert episode_endings.describe(0, e, set()) == (
        "episode 0: horizon after 600 steps; after opening: handle held 5 of 40 steps, grip on 38, "
        "closest to rest 0.21 m")


def test_an_open_tasks_approach_before_opening_is_in_the_episode_line():
    e = episode_endings.Ending("horizon", 600, [], closed_steps=600, closed_held_handle=18, closest_handle=0.094,
                               let_go=1, pulled_off=3, opening_progress=0.48)
    assert episode_endings.describe(4, e, set()) == (
        "episode 4: horizon after 600 steps; before opening: closest to the handle 0.09 m, handle held 18 of 600 "
        "steps, lost 4 times (1 let go, 3 pulled off), joint at most 48% of the open threshold")


def test_the_closed_phase_keeps_the_closest_approach_the_held_steps_the_losses_and_the_furthest_opening():
    class Spy:  # what StepSpy reads off the world after each step
        def __init__(self, holding_handle, handle_distance, open_fraction):
            self.holding_handle, self.handle_distance = holding_handle, handle_distance
            self.open_fraction = open_fraction

    phase = episode_endings.ClosedPhase()
    steps = ((Spy(False, 0.9, 0.0), False), (Spy(True, 0.05, 0.2), True), (Spy(True, 0.08, 0.6), True),
             (Spy(False, 0.3, 0.55), True),  # lost with the grip on: pulled off
             (Spy(False, 0.2, 0.55), False),  # not held before either: no loss
             (Spy(True, 0.1, 0.5), True), (Spy(False, 0.1, 0.5), False))  # lost with the grip off: let go
    for spy, grip_on in steps:
        phase.add(spy, grip_on)
    assert (phase.steps, phase.held_handle, phase.closest_handle, phase.progress) == (7, 3, 0.05, 0.6)
    assert (phase.let_go, phase.pulled_off) == (1, 1)


def test_with_a_force_limit_the_line_gives_the_largest_force_and_the_accumulated_sum():
    e = episode_endings.Ending("success", 250, [], peak_force=1.26, force_sum=8.04)
    assert episode_endings.describe(7, e, set(), forces=True) == (
        "episode 7: success after 250 steps; largest contact force 1.3 kN, accumulated 8.0 kN")


def test_a_self_contact_is_marked_in_the_episode_line():
    e = episode_endings.Ending("force", 12, [(40.0, "elbow_flex_link", "torso_lift_link"),
                                             (31.0, "gripper_link", "scene-0_static_0")])
    line = episode_endings.describe(3, e, {"elbow_flex_link", "torso_lift_link", "gripper_link"})
    assert line == ("episode 3: force after 12 steps; hardest contacts elbow_flex_link-torso_lift_link 40.0 kN "
                    "(self), gripper_link-scene-0_static_0 31.0 kN")


@pytest.fixture(scope="module")
def pick_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("pick_run")
    cfg = tiny_cfg(["experiment=cpu_pick", "scale=smoke", "scale.total_steps=32"])
    make_runner(cfg, run_dir).run()
    return run_dir


@pytest.mark.slow
def test_prints_each_episode_and_the_count_of_each_ending(pick_run, capsys):
    assert episode_endings.main([str(pick_run), "--episodes", "2", "--split", "eval"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("FetchPick-v0, checkpoint at ") and out[0].endswith(
        "eval split, sampled actions, force limit none")
    rows = [EPISODE.fullmatch(line) for line in out if line.startswith("episode")]
    assert [int(r.group(1)) for r in rows] == [0, 1]
    counts = dict(re.findall(r"(\w+) (\d+)", out[-1].removeprefix("endings: ")))
    assert set(counts) == set(episode_endings.ENDINGS) and sum(map(int, counts.values())) == 2
    for r in rows:
        assert int(counts[r.group(2)]) >= 1


@pytest.mark.slow
def test_a_limit_too_high_to_end_anything_measures_every_episodes_forces(pick_run, capsys):
    assert episode_endings.main([str(pick_run), "--episodes", "1", "--force_limit", "1e12"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].endswith("train split, sampled actions, force limit 1e+09 kN")
    peak, total = map(float, re.search(r"largest contact force ([\d.]+) kN, accumulated ([\d.]+) kN", out[1]).groups())
    # each counted rise lifts the level and the sum alike, so the sum stays >= the level and >= the peak - 20 N
    assert 0.0 <= peak <= total + 0.02 + 0.1  # (+ 0.1: both printed to 0.1 kN)


@pytest.mark.parametrize("argv,problem", [(["--split", "val"], "--split must be train or eval"),
                                          (["--episodes", "0"], "--episodes must be >= 1"),
                                          (["--force_limit", "-1"], "--force_limit must be > 0 newtons")])
def test_bad_options_are_refused_by_name(argv, problem, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        episode_endings.main([str(tmp_path / "no_run"), *argv])
    assert exc.value.code == 2 and problem in capsys.readouterr().err


def test_a_missing_checkpoint_is_one_line(tmp_path, capsys):
    assert episode_endings.main([str(tmp_path / "no_run")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("checkpoint error:") and err.count("\n") == 1


@pytest.mark.slow
def test_a_policy_export_without_optimizer_state_runs(pick_run, tmp_path, capsys):
    from auxdistill.checkpoint import main as export

    export([str(pick_run), str(tmp_path / "policy.pt")])
    capsys.readouterr()
    assert episode_endings.main([str(tmp_path / "policy.pt"), "--episodes", "1", "--split", "eval"]) == 0
    assert capsys.readouterr().out.splitlines()[-1].startswith("endings: ")


class _OraclePolicy:
    """The scripted oracle behind the policy interface run_episode plays (deterministic)."""

    def __init__(self, env):
        self.env, self.oracle = env, None

    def initial_hidden(self, batch, device=None):
        self.oracle = None  # built on the first act, after the episode's reset
        return None

    def act(self, obs, hidden, starts, info):
        from tasks.scripted import make_oracle

        self.oracle = self.oracle or make_oracle(self.env)
        return torch.as_tensor(self.oracle.act(), dtype=torch.float32).reshape(1, -1), None

    def action_std(self):
        return torch.zeros(10)


@pytest.mark.slow
def test_the_oracles_open_cabinet_episode_lets_go_of_the_handle_and_reaches_rest():
    from tasks.multitask.envspec import env_make_kwargs, import_registrations
    from tasks.multitask.vector import VectorTaskEnv

    import_registrations()
    env_id = "FetchOpenCabinet-v0"
    kw = env_make_kwargs(env_id, 1, "physx_cpu", "state", 64, "eval", "all", [], None, "base", {}, [], {})
    env = VectorTaskEnv([env_id], 1, [0], 8, {env_id: kw}, seed=0)
    try:
        world = env.env.unwrapped
        e = episode_endings.run_episode(_OraclePolicy(env.env), env, world, episode_endings.StepSpy(world), 0,
                                        deterministic=True, opens=True)
    finally:
        env.close()
    assert e.how == "success" and e.pairs == []
    assert 0 < e.open_steps < e.steps
    assert 0 < e.held_handle < e.open_steps and e.grip_on <= e.open_steps  # it lets go before the end
    assert e.closest_rest < 0.15  # the success tolerance
