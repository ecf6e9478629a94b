"""The scripted oracle proves the task solvable; plan-state transitions; handle-driven opening."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from tasks.scripted import run_episode

# eval episodes (episode cache v2) the oracle solves, checked when these tests were written: it
# solved the first 4 of each kind but one (closed cabinet 7, whose pick stage runs out)
EASY_IDS = (0, 4, 2)  # plain, open_fridge, open_cabinet
HARD_IDS = (3, 1)  # closed_cabinet, closed_fridge


@pytest.mark.slow
@pytest.mark.parametrize("ep_id", EASY_IDS)
def test_oracle_solves_easy(env, eval_episodes, ep_id):
    res = run_episode(env, eval_episodes[ep_id], seed=0)
    assert res["success"], res["steps"]
    assert np.isfinite(res["ret"]) and res["ret"] > 1.0


@pytest.mark.slow
def test_oracle_closed_cabinet_opens_drawer_through_handle(env, eval_episodes):
    u = env.unwrapped
    seen = dict(held=False, stages=[], q_when_released=None)

    def on_step(env_, obs, info, a):
        if bool(u.holding_drawer[0]):
            seen["held"] = True
        seen["stages"].append(int(info["plan_stage"][0]))
        assert torch.isfinite(torch.as_tensor(obs)).all()

    res = run_episode(env, eval_episodes[HARD_IDS[0]], seed=0, on_step=on_step)
    assert seen["held"] and res["success"]
    assert u.drawer_qpos[0] >= 0.45 - 1e-3  # opened by pulling the handle


@pytest.mark.slow
def test_oracle_closed_fridge_plan_state(env, eval_episodes):
    u = env.unwrapped
    log = []

    def on_step(env_, obs, info, a):
        log.append(dict(stage=int(info["plan_stage"][0]), picked=bool(info["plan_picked"][0]),
                        opened=bool(info["plan_opened"][0]), holding=bool(info["plan_holding"][0]),
                        door=bool(u.holding_fridge[0]), rec=int(info["plan_receptacle"][0]),
                        r=float(torch.as_tensor(env_.unwrapped.compute_dense_reward(None, None, info))[0])))

    env.reset(seed=0, options={"episodes": [eval_episodes[HARD_IDS[1]]]})
    assert not env.unwrapped.opened[0]
    res = run_episode(env, eval_episodes[HARD_IDS[1]], seed=0, on_step=on_step)
    assert res["success"]
    assert all(x["rec"] == 1 for x in log)  # object starts in the fridge
    stages = [x["stage"] for x in log]
    # stage sequence: open -> pick -> place, never going back
    assert stages[0] == 0 and stages[-1] == 2 and all(b >= a for a, b in zip(stages, stages[1:]))
    first_open = next(i for i, x in enumerate(log) if x["opened"])
    first_pick = next(i for i, x in enumerate(log) if x["picked"])
    assert any(x["door"] for x in log[:first_open + 1])  # opened through the handle
    assert first_open < first_pick
    assert all(x["opened"] for x in log[first_open:]) and all(x["picked"] for x in log[first_pick:])  # sticky
    assert log[first_pick]["holding"] and not log[-1]["holding"]
    assert u.fridge_qpos[0] >= 1.22
    assert all(np.isfinite(x["r"]) for x in log)


@pytest.mark.slow
def test_oracle_beats_random_return(env, eval_episodes):
    ep = eval_episodes[EASY_IDS[0]]
    oracle = run_episode(env, ep, seed=1)["ret"]
    env.reset(seed=1, options={"episodes": [ep]})
    rng = np.random.default_rng(0)
    ret = 0.0
    for _ in range(300):
        _, r, term, trunc, _ = env.step(rng.uniform(-1, 1, 10).astype(np.float32))
        ret += float(r[0])
        if term[0] or trunc[0]:
            break
    assert oracle > ret + 1.0


@pytest.mark.slow
def test_oracle_cli_last_line(capsys):
    from auxdistill.oracle import main

    assert main(["split=eval", "difficulty=easy", "episodes=1", "seed=3"]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("success_rate=") and last.endswith("episodes=1")
    assert main(["bogus=1"]) == 2
    assert capsys.readouterr().err.startswith("auxdistill-oracle: unknown argument 'bogus'")


@pytest.mark.parametrize("arg,message", [
    ("episodes=0", "episodes must be >= 1, got 0"),
    ("split=test", "split='test' is not one of train, eval"),
    ("difficulty=medium", "difficulty='medium' is not one of easy, hard, all"),
    ("env_id=FetchRearange-v0", "env_id='FetchRearange-v0' is not one of FetchRearrange-v0"),
    ("env_id=FetchPick-v0 difficulty=hard", "difficulty=hard: FetchPick-v0 has no easy and hard episodes"),
    ("episodes", "arguments are key=value, got 'episodes'"),
])
def test_oracle_cli_refuses_bad_values_in_one_line(arg, message, capsys):
    from auxdistill.oracle import main

    assert main(arg.split()) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"auxdistill-oracle: {message}") and err.count("\n") == 1
