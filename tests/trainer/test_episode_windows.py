"""EpisodeWindows: the per-task shares of the last episodes' outcomes, checked against counts by hand."""
from __future__ import annotations

import torch

from auxdistill.metrics import EPISODE_OUTCOMES, EPISODE_WINDOW, EpisodeWindows


def _info(**flags) -> dict:
    n = len(next(iter(flags.values())))
    info = {f"episode_{k}": torch.zeros(n, dtype=torch.bool) for k in EPISODE_OUTCOMES if k != "horizon"}
    info["episode_return"] = torch.zeros(n)
    info.update({f"episode_{k}": torch.tensor(v) for k, v in flags.items()})
    return info


def test_stage_and_end_shares_per_task_and_the_finish_rate():
    w = EpisodeWindows(["open_fridge", "pick"])
    # four finished episodes: open_fridge opened twice (one succeeded), pick picked once and ran out
    done = torch.tensor([True, True, True, True, False])
    trunc = torch.tensor([False, True, False, True, True])
    info = _info(success=[True, False, False, False, False], opened=[True, True, False, False, True],
                 picked=[False, False, True, False, False], failed=[False, False, True, False, False],
                 released=[False, False, True, False, False], **{"return": [1.0, 0.2, 0.3, 0.1, 9.0]})
    task = torch.tensor([0, 0, 1, 1, 0])
    w.record(done, trunc, info, task)
    row = w.rates({"open_fridge", "pick"})
    assert row["train/opened/open_fridge"] == 1.0 and row["train/success/open_fridge"] == 0.5
    assert row["train/horizon/open_fridge"] == 0.5  # the truncated one without success or failure
    assert abs(row["train/return/open_fridge"] - 0.6) < 1e-6  # the slot that did not finish is not counted
    assert row["train/picked/pick"] == 0.5 and row["train/released/pick"] == 0.5
    assert row["train/horizon/pick"] == 0.5 and row["train/opened/pick"] == 0.0
    assert row["train/finish/pick"] == 0.0  # 0 successes of 1 pick
    assert "train/finish/open_fridge" not in row  # nothing picked


def test_a_window_keeps_the_last_episodes_and_a_checkpoint_without_an_outcome_resumes():
    w = EpisodeWindows(["pick"])
    for k in range(EPISODE_WINDOW + 5):
        w.record(torch.tensor([True]), torch.tensor([False]), _info(success=[k >= 5], opened=[k >= 5]),
                 torch.tensor([0]))
    assert w.rates({"pick"})["train/success/pick"] == 1.0  # the first five fell out of the window
    old = w.state_dict()
    del old["pick"]["opened"]  # a checkpoint from before the outcome existed
    fresh = EpisodeWindows(["pick"])
    fresh.load_state_dict(old)
    row = fresh.rates({"pick"})
    assert row["train/success/pick"] == 1.0 and "train/opened/pick" not in row
