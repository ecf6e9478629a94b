"""Evaluation summaries: difficulty comes from whether the receptacle started closed, not from
which receptacle holds the object (an easy episode may start in an already-open fridge)."""
import pytest

from auxdistill.evaluate import difficulty_quotas, summarize


def ep(receptacle, hard, success, picked=False):
    return {"receptacle": receptacle, "hard": hard, "success": success, "picked": picked or success,
            "opened": success, "placed": success, "return": 0.0, "length": 10}


def test_open_fridge_episode_counts_as_easy():
    eps = [ep(1, False, True), ep(0, False, False, picked=True), ep(1, True, False), ep(2, True, True)]
    res = summarize(eps, "all")
    assert res["easy"]["episodes"] == 2 and res["easy"]["success"] == 0.5
    assert res["easy"]["picked"] == 1.0
    assert res["hard"]["episodes"] == 2 and res["hard"]["success"] == 0.5
    assert res["all"] == {"success": 0.5, "picked": 0.75, "opened": 0.5, "placed": 0.5, "episodes": 4}
    assert set(summarize(eps, "hard")) == {"hard"}


@pytest.mark.parametrize("difficulty,n,expected", [
    ("all", 300, {"easy": 100, "hard": 200}),  # the paper's 100 easy + 200 hard
    ("all", 2, {"easy": 1, "hard": 1}),
    ("all", 1, {"easy": 1, "hard": 1}),
    ("easy", 5, {"easy": 5}),
    ("hard", 7, {"hard": 7}),
])
def test_difficulty_quotas(difficulty, n, expected):
    assert difficulty_quotas(difficulty, n) == expected


class _EpisodeLog:
    """Passes a batched env through and logs (slot, return) of every episode it finishes."""

    def __init__(self, env):
        self.env, self.finished = env, []

    def step(self, action):
        out = self.env.step(action)
        info = out[-1]
        for b in info["episode_done"].nonzero(as_tuple=True)[0].tolist():
            self.finished.append((b, float(info["episode_return"][b])))
        return out

    def __getattr__(self, name):
        return getattr(self.env, name)


def test_run_episodes_takes_each_slots_first_quota_of_episodes():
    import torch

    from auxdistill.config.schema import PolicyConfig
    from auxdistill.envs.toy import ToyTaskEnv
    from auxdistill.evaluate import run_episodes
    from auxdistill.model import ActorCritic

    # 3 slots, 7 episodes: quotas 3, 2, 2. Slot 2 runs the aux task of half the horizon and finishes
    # episodes fastest; it must not fill the quota of the others.
    env = _EpisodeLog(ToyTaskEnv(["FetchRearrange-v0", "FetchPick-v0"], [0, 0, 1],
                                 [0, 0, 1], 4, horizon_scale=0.2))
    torch.manual_seed(0)
    model = ActorCritic(env.obs_shapes, 10, 4, PolicyConfig(hidden_size=8, critic_hidden=8), 3e-4).eval()
    out = run_episodes(model, env, episodes=7, seed=3)
    first = {b: [r for s, r in env.finished if s == b] for b in range(3)}
    assert len(out) == 7 and len(first[2]) >= 4  # slot 2 finished twice its quota meanwhile
    expected = sorted(first[0][:3] + first[1][:2] + first[2][:2])
    assert sorted(e["return"] for e in out) == pytest.approx(expected)
    again = run_episodes(model, _EpisodeLog(env.env), episodes=7, seed=3)
    assert again == out  # deterministic for a seed


def test_stochastic_evaluation_samples_the_policys_gaussian_reproducibly():
    import math

    import torch

    from auxdistill.config.schema import PolicyConfig
    from auxdistill.envs.toy import ToyTaskEnv
    from auxdistill.evaluate import run_episodes
    from auxdistill.model import ActorCritic

    class ActionLog(_EpisodeLog):
        def step(self, action):
            self.actions.append(action.clone())
            return super().step(action)

    def run(deterministic, seed):
        env = ActionLog(ToyTaskEnv(["FetchRearrange-v0"], [0, 0], [0, 0], 4))
        env.actions = []
        out = run_episodes(model, env, episodes=6, seed=seed, deterministic=deterministic)
        return out, torch.cat(env.actions)

    torch.manual_seed(0)
    model = ActorCritic(ToyTaskEnv(["FetchRearrange-v0"], [0], [0], 4).obs_shapes, 10, 4,
                        PolicyConfig(hidden_size=8, critic_hidden=8), 3e-4).eval()
    with torch.no_grad():  # mean 0, std 0.3: the sampled actions are N(0, 0.09) (clamped at 3.3 sigma)
        model.actor_mean.weight.zero_()
        model.actor_mean.bias.zero_()
        model.log_std.fill_(math.log(0.3))
    _, mean_actions = run(True, 3)
    assert torch.count_nonzero(mean_actions) == 0
    out, actions = run(False, 3)
    assert actions.numel() > 2000
    assert actions.std().item() == pytest.approx(0.3, rel=0.05)
    assert actions.mean().item() == pytest.approx(0.0, abs=0.02)
    again, actions_again = run(False, 3)
    assert again == out and torch.equal(actions, actions_again)  # seeded
    _, other = run(False, 4)
    assert not torch.equal(other[:10], actions[:10])
