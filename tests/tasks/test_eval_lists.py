"""The fixed evaluation lists on the real world env, through the production path (make_env -> CPU
worker pool -> run_episodes): the same records whatever the eval-env count and seed."""
from __future__ import annotations

import pytest
import torch

from auxdistill.config.schema import ObsConfig, PolicyConfig, SimConfig, TaskConfig
from auxdistill.envs.factory import TaskLayout, make_env
from auxdistill.evaluate import run_episodes
from auxdistill.model import ActorCritic


@pytest.mark.slow
def test_a_listed_hard_episode_gives_the_same_record_on_one_or_two_eval_envs():
    """Two envs: slot 0 plays episode 0 beside a second slot (which replays it, uncounted), in
    another worker layout and under another reset seed than the one-env run."""
    task = TaskConfig()
    records = {}
    for n in (2, 1):
        layout = TaskLayout(("rearrange",), ("FetchRearrange-v0",), (0,), (0,), n, task.max_tasks)
        env = make_env(layout, task, ObsConfig(), SimConfig(num_workers=n), seed=7 * n, split="eval",
                       difficulty="hard", training=False)
        try:
            torch.manual_seed(0)
            model = ActorCritic(env.obs_shapes, 10, task.max_tasks,
                                PolicyConfig(hidden_size=16, critic_hidden=16), 3e-4).eval()
            records[n] = run_episodes(model, env, episodes=1, seed=100 + n)
        finally:
            env.close()
    assert [e["episode_index"] for e in records[1]] == [0] == [e["episode_index"] for e in records[2]]
    for a, b in zip(records[2], records[1]):
        assert (a["length"], a["success"], a["hard"], a["receptacle"]) == \
            (b["length"], b["success"], b["hard"], b["receptacle"])
        assert a["return"] == pytest.approx(b["return"], abs=1e-4)
