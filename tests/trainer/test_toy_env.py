"""The toy env follows tasks/api.py: shapes and dtypes, auto-reset with final_obs, truncation at the
horizon vs termination on success, sticky plan state, snapshots."""
import torch

from auxdistill.envs.toy import STATE_DIM, TOY_KINDS, ToyTaskEnv
from tasks.api import ACTION_DIM


def _env(**kw):
    ids = ["FetchRearrange-v0", "FetchPick-v0", "FetchPlace-v0"]
    return ToyTaskEnv(ids, [0, 0, 1, 1, 2, 2], [0, 0, 1, 1, 2, 2], 8, **kw)


def test_contract_shapes_and_types():
    env = _env(obs_mode="rgbd", camera_size=16)
    obs, info = env.reset(seed=0)
    assert obs["state"].shape == (6, STATE_DIM) and obs["task_onehot"].shape == (6, 8)
    assert obs["depth"].shape == (6, 1, 16, 16) and obs["depth"].dtype == torch.float32
    assert obs["rgb"].shape == (6, 3, 16, 16) and obs["rgb"].dtype == torch.uint8
    assert env.obs_shapes["depth"] == (1, 16, 16)
    obs, rew, term, trunc, info = env.step(torch.zeros(6, ACTION_DIM))
    assert rew.shape == (6,) and term.dtype == torch.bool and trunc.dtype == torch.bool
    assert info["plan_receptacle"].dtype == torch.long and set(info["final_obs"]) == set(obs)


def test_truncation_at_horizon_and_auto_reset():
    env = _env()
    env.reset(seed=1)
    H = TOY_KINDS["FetchPick-v0"].horizon
    zero = torch.zeros(6, ACTION_DIM)
    zero[:, 9] = -1.0  # never grip: nothing can succeed
    for t in range(H):
        obs, rew, term, trunc, info = env.step(zero)
    assert not term.any()
    assert trunc[2:].all() and not trunc[:2].any()  # pick/place horizon 30, rearrange 60
    assert info["episode_done"][2:].all() and (info["episode_length"][2:] == H).all()
    # Auto-reset: the place task starts held again, final_obs holds the old episode.
    assert info["plan_holding"][4:].all()
    assert not torch.equal(info["final_obs"]["state"][2:], obs["state"][2:])


def test_success_terminates_and_plan_state_is_sticky():
    env = ToyTaskEnv(["FetchPick-v0"], [0], [0], 8)
    env.reset(seed=2)
    for _ in range(30):
        rel = env._s["obj"] - env._s["ee"]
        a = torch.zeros(1, ACTION_DIM)
        a[0, :3] = (rel / 0.1).clamp(-1, 1)[0]
        a[0, 9] = 1.0
        obs, rew, term, trunc, info = env.step(a)
        if term.any():
            break
    assert term.all() and info["episode_success"].all() and info["episode_picked"].all()
    assert rew.item() > 5.0


def test_snapshot_restores_identically():
    a = _env()
    a.reset(seed=3)
    act = torch.rand(6, ACTION_DIM) * 2 - 1
    a.step(act)
    snap = a.state_dict()
    out1 = [a.step(act)[1] for _ in range(40)]
    b = _env()
    b.load_state_dict(snap)
    out2 = [b.step(act)[1] for _ in range(40)]
    assert all(torch.equal(x, y) for x, y in zip(out1, out2))


def test_kinds_restrict_the_receptacles_as_the_worlds_do():
    """Easy kinds start open (toy receptacle 0); closed_fridge / closed_cabinet are 1 / 2."""
    def receptacles(**kw):
        env = ToyTaskEnv(["FetchRearrange-v0"], [0] * 64, [0] * 64, 4, **kw)
        return set(env.reset(seed=0)[1]["plan_receptacle"].tolist())

    assert receptacles() == {0, 1, 2}
    assert receptacles(kinds=["plain", "open_cabinet", "open_fridge", "closed_fridge"]) == {0, 1}
    assert receptacles(kinds=["closed_cabinet"], difficulty="hard") == {2}
    import pytest

    with pytest.raises(ValueError, match="unknown episode kinds"):
        ToyTaskEnv(["FetchRearrange-v0"], [0], [0], 4, kinds=["ajar"])
    with pytest.raises(ValueError, match="no receptacle left"):
        ToyTaskEnv(["FetchRearrange-v0"], [0], [0], 4, kinds=["closed_fridge"], difficulty="easy")


def test_indexed_reset_plays_a_fixed_episode_per_index_and_split():
    env = ToyTaskEnv(["FetchRearrange-v0"], [0] * 3, [0] * 3, 4)
    obs, _ = env.reset(seed=1, options={"episode_index": [4, 0, 4]})
    assert torch.equal(obs["state"][0], obs["state"][2]) and not torch.equal(obs["state"][0], obs["state"][1])
    again, _ = env.reset(seed=9, options={"episode_index": [0, 4, 1]})
    assert torch.equal(again["state"][1], obs["state"][0]) and torch.equal(again["state"][0], obs["state"][1])
    other = ToyTaskEnv(["FetchRearrange-v0"], [0] * 3, [0] * 3, 4, split="eval")
    assert not torch.equal(other.reset(options={"episode_index": [4, 0, 4]})[0]["state"], obs["state"])
