"""obs.prev_action (docs/fidelity.md row 7a): the previous action as a policy input. The wrapper's
observation against the actions taken, zeroed at every episode start; the policy's embedding and
the one-hot's place in the LSTM input; checkpoints that do and do not read it."""
import pytest
import torch

from auxdistill.config.schema import PolicyConfig
from auxdistill.envs.prev_action import PREV_ACTION_KEY, PrevActionObs
from auxdistill.envs.toy import ToyTaskEnv
from auxdistill.model import ActorCritic
from tests.trainer.conftest import make_runner, tiny_cfg

K = 4


def _toy(seed=0, horizon_scale=0.05):
    # A short horizon, so that episodes end (and restart) within a few steps.
    return ToyTaskEnv(["FetchPick-v0"], [0, 0, 0], [0, 0, 0], K, seed=seed, horizon_scale=horizon_scale)


def test_the_observation_is_the_clipped_last_action_and_zero_at_each_episode_start():
    env = PrevActionObs(_toy())
    assert env.obs_shapes[PREV_ACTION_KEY] == (10,)
    obs, _ = env.reset(seed=1)
    assert torch.equal(obs[PREV_ACTION_KEY], torch.zeros(3, 10))
    gen = torch.Generator().manual_seed(0)
    restarts = 0
    for _ in range(40):
        action = 2.0 * torch.randn(3, 10, generator=gen)  # partly outside [-1, 1]
        obs, _, term, trunc, info = env.step(action)
        done = term | trunc
        restarts += int(done.sum())
        want = torch.where(done.view(-1, 1), torch.zeros(3, 10), action.clamp(-1, 1))
        assert torch.equal(obs[PREV_ACTION_KEY], want)
        if done.any():  # the finished episode's last obs saw the action that ended it
            assert torch.equal(info["final_obs"][PREV_ACTION_KEY][done], action.clamp(-1, 1)[done])
    assert restarts > 0  # the check above met episode starts


def test_a_restored_env_continues_identically_through_the_wrapper():
    a, b = PrevActionObs(_toy(seed=3)), PrevActionObs(_toy(seed=4))
    a.reset(seed=3)
    a.step(torch.full((3, 10), 0.3))
    b.load_state_dict(a.state_dict())
    act = torch.full((3, 10), -0.7)
    oa, ob = a.step(act)[0], b.step(act)[0]
    assert all(torch.equal(oa[k], ob[k]) for k in oa)


def test_a_wrong_action_shape_is_refused_before_stepping():
    env = PrevActionObs(_toy())
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be \(3, 10\)"):
        env.step(torch.zeros(3, 7))


def test_the_policy_embeds_the_previous_action_after_the_vectors():
    shapes = {"state": (6,), "task_onehot": (K,), PREV_ACTION_KEY: (10,)}
    cfg = PolicyConfig(hidden_size=8, critic_hidden=8, prev_action_embed=5)
    m = ActorCritic(shapes, 10, K, cfg, 3e-4)
    assert m.lstm.input_size == 6 + K + 5 and m.prev_action_embed.in_features == 10
    T, B = 2, 3
    obs = {"state": torch.rand(T, B, 6), "task_onehot": torch.eye(K)[torch.tensor([[0, 1, 2], [3, 0, 1]])],
           PREV_ACTION_KEY: torch.rand(T, B, 10)}
    x = m.embed_seq(obs)
    assert torch.equal(x[..., m.task_onehot_slice], obs["task_onehot"])
    with torch.no_grad():
        assert torch.allclose(x[..., -5:], m.prev_action_embed(obs[PREV_ACTION_KEY]))
    with pytest.raises(KeyError, match="obs.prev_action"):
        m.embed_seq({k: v for k, v in obs.items() if k != PREV_ACTION_KEY})


def test_checkpoints_read_the_previous_action_only_where_they_were_trained_with_it(tmp_path):
    from auxdistill.evaluate import policy_from_checkpoint, train_config_of

    for name, extra in (("plain", []), ("with", ["obs.prev_action=true"])):
        make_runner(tiny_cfg(["scale.total_steps=64", *extra]), tmp_path / name).run()
    ck_plain, ck_prev = (torch.load(tmp_path / n / "checkpoints" / "last.pt", weights_only=False)
                         for n in ("plain", "with"))
    shapes = {"state": (20,), "task_onehot": (8,)}  # the toy env's, at the tiny run's task.max_tasks
    # A plain checkpoint ignores a previous-action observation; one trained with it needs it.
    plain = policy_from_checkpoint(ck_plain, train_config_of(ck_plain), {**shapes, PREV_ACTION_KEY: (10,)}, "cpu")
    assert plain.prev_action_embed is None
    prev = policy_from_checkpoint(ck_prev, train_config_of(ck_prev), {**shapes, PREV_ACTION_KEY: (10,)}, "cpu")
    assert prev.prev_action_embed is not None
    with pytest.raises(ValueError, match="obs.prev_action=true"):
        policy_from_checkpoint(ck_prev, train_config_of(ck_prev), shapes, "cpu")
