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
