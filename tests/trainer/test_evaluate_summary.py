"""Evaluation summaries: difficulty comes from whether the receptacle started closed, not from
which receptacle holds the object (an easy episode may start in an already-open fridge)."""
import pytest

from auxdistill.evaluate import difficulty_quotas, summarize


def ep(receptacle, hard, success, picked=False, failed=False, wrong_pick=False):
    return {"receptacle": receptacle, "hard": hard, "success": success, "picked": picked or success,
            "opened": success, "placed": success, "failed": failed, "wrong_pick": wrong_pick,
            "return": 0.0, "length": 10}


def test_open_fridge_episode_counts_as_easy():
    eps = [ep(1, False, True), ep(0, False, False, picked=True), ep(1, True, False, failed=True, wrong_pick=True),
           ep(2, True, True)]
    res = summarize(eps, "all")
    assert res["easy"]["episodes"] == 2 and res["easy"]["success"] == 0.5
    assert res["easy"]["picked"] == 1.0
    assert res["hard"]["episodes"] == 2 and res["hard"]["success"] == 0.5
    assert res["all"] == {"success": 0.5, "picked": 0.75, "opened": 0.5, "placed": 0.5, "failed": 0.25,
                          "wrong_pick": 0.25, "episodes": 4}
    assert res["hard"]["failed"] == 0.5 and res["easy"]["failed"] == 0.0
    assert set(summarize(eps, "hard")) == {"hard"}


def test_a_task_without_difficulties_has_the_all_group_only():
    eps = [ep(0, False, True), ep(0, False, False)]
    assert summarize(eps, "all", by_difficulty=False) == {
        "all": {"success": 0.5, "picked": 0.5, "opened": 0.5, "placed": 0.5, "failed": 0.0, "wrong_pick": 0.0,
                "episodes": 2}}


@pytest.mark.parametrize("difficulty,n,ratio,by_difficulty,expected", [
    ("all", 300, (1, 2), True, {"easy": 100, "hard": 200}),  # the paper's 100 easy + 200 hard
    ("all", 100, (1, 1), True, {"easy": 50, "hard": 50}),  # Tables 2 and 4: All = (Easy + Hard) / 2
    ("all", 10, (1, 2), True, {"easy": 3, "hard": 7}),
    ("all", 2, (1, 2), True, {"easy": 1, "hard": 1}),
    ("all", 1, (1, 2), True, {"easy": 1, "hard": 1}),
    ("all", 2, (5, 1), True, {"easy": 1, "hard": 1}),
    ("easy", 5, (1, 2), True, {"easy": 5}),
    ("hard", 7, (1, 2), True, {"hard": 7}),
    ("all", 300, (1, 2), False, {"all": 300}),  # Category Pick: one episode list, no duplicates
])
def test_difficulty_quotas(difficulty, n, ratio, by_difficulty, expected):
    assert difficulty_quotas(difficulty, n, ratio, by_difficulty) == expected


def test_task_quotas_read_the_task():
    from auxdistill.config.schema import TaskConfig
    from auxdistill.evaluate import task_quotas

    assert task_quotas(TaskConfig(), "all", 300) == {"easy": 100, "hard": 200}
    assert task_quotas(TaskConfig(eval_easy_hard=[1, 1]), "all", 300) == {"easy": 150, "hard": 150}
    assert task_quotas(TaskConfig(env_id="FetchCategoryPick-v0"), "all", 300) == {"all": 300}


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


def _policy(obs_shapes):
    import torch

    from auxdistill.config.schema import PolicyConfig
    from auxdistill.model import ActorCritic

    torch.manual_seed(0)
    return ActorCritic(obs_shapes, 10, 4, PolicyConfig(hidden_size=8, critic_hidden=8), 3e-4).eval()


def test_run_episodes_plays_the_fixed_list_whatever_the_number_of_envs():
    """Episodes 0 .. n-1 of the list, each once and in order, with the same outcome on 1, 2 or 3
    eval envs (waves of 3, 3, 1 on three envs): what a slot plays after its episode ended is not
    counted, however fast it finishes."""
    from auxdistill.envs.toy import ToyTaskEnv
    from auxdistill.evaluate import run_episodes

    def toy(n, split="eval"):
        return _EpisodeLog(ToyTaskEnv(["FetchRearrange-v0"], [0] * n, [0] * n, 4, horizon_scale=0.5, split=split))

    model = _policy(toy(1).obs_shapes)
    three = toy(3)
    out = run_episodes(model, three, episodes=7, seed=3)
    assert [e["episode_index"] for e in out] == list(range(7))
    assert len(three.finished) > 7  # slots stepped on after their episode ended, uncounted
    for n in (1, 2):
        other = run_episodes(model, toy(n), episodes=7, seed=11)
        assert [(e["length"], e["success"], e["hard"]) for e in other] == \
            [(e["length"], e["success"], e["hard"]) for e in out]
        assert [e["return"] for e in other] == pytest.approx([e["return"] for e in out], abs=1e-5)
    train = run_episodes(model, toy(3, "train"), episodes=7, seed=3)
    assert [e["return"] for e in train] != [e["return"] for e in out]  # the splits' lists differ
    assert run_episodes(model, toy(3), episodes=7, seed=3) == out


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
        out = run_episodes(model, env, episodes=6, seed=3, deterministic=deterministic, noise_seed=seed)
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


def test_sampled_actions_are_seeded_from_the_episode_not_the_slot():
    """The stochastic protocol gives every listed episode the same noise whatever its batch slot
    and the number of eval envs (the rows of a table stay paired): 7 episodes on 1, 2 or 3 envs
    end identically. Before, one generator was shared by the batch, so the noise an episode drew
    depended on its slot and on B."""
    import math

    import torch

    from auxdistill.envs.toy import ToyTaskEnv
    from auxdistill.evaluate import run_episodes

    def toy(n):
        return ToyTaskEnv(["FetchRearrange-v0"], [0] * n, [0] * n, 4, horizon_scale=0.5, split="eval")

    model = _policy(toy(1).obs_shapes)
    with torch.no_grad():
        model.log_std.fill_(math.log(0.5))  # noise large enough to change the outcomes
    runs = [run_episodes(model, toy(n), episodes=7, seed=3, deterministic=False) for n in (1, 2, 3)]
    keyed = [[(e["episode_index"], e["length"], e["success"], round(e["return"], 4)) for e in r] for r in runs]
    assert keyed[0] == keyed[1] == keyed[2]
    mean = run_episodes(model, toy(3), episodes=7, seed=3)
    assert [round(e["return"], 4) for e in mean] != [k[3] for k in keyed[0]]  # the noise mattered


def test_pooling_the_cells_is_summarising_their_episodes_together():
    from auxdistill.evaluate import pool_cells

    easy = [ep(0, False, True), ep(1, False, False, picked=True)]
    hard = [ep(1, True, False, failed=True), ep(2, True, True), ep(2, True, False)]
    res = summarize(easy + hard, "all")
    pooled = pool_cells(res["easy"], res["hard"])
    assert pooled.keys() == res["all"].keys()
    assert pooled == pytest.approx(res["all"])


def test_an_easy_re_evaluation_pools_the_all_cell_again(tmp_path):
    """auxdistill-eval difficulty=easy replaces the easy cell; the All cell, the pool of easy and
    hard, must not keep the old easy episodes."""
    from auxdistill.evaluate import write_eval_json

    path = tmp_path / "eval.json"
    easy = [ep(0, False, True)] * 2 + [ep(0, False, False)] * 2
    hard = [ep(1, True, True)] + [ep(1, True, False)] * 3
    write_eval_json(path, 100, "ck.pt", "train", {"stochastic": summarize(easy + hard, "all")})
    better_easy = [ep(0, False, True)] * 4
    data = write_eval_json(path, 100, "ck.pt", "train", {"stochastic": summarize(better_easy, "easy")})
    cells = data["results"]["train"]
    assert cells["easy"]["success"] == 1.0 and cells["hard"]["success"] == 0.25
    assert cells["all"] == pytest.approx(summarize(better_easy + hard, "all")["all"])
    assert cells["all"]["success"] == pytest.approx(5 / 8) and cells["all"]["episodes"] == 8
