"""What a learning-benchmark run keeps in git: the trainer's episode-outcome and action-std metrics,
and a policy export (no optimizer, no rollout state) that auxdistill-eval evaluates exactly as it
evaluates the full checkpoint."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from auxdistill.checkpoint import load_checkpoint
from auxdistill.checkpoint import main as export_main

REPO = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "0"}
TOY = ["sim.toy_env=true", "scale=smoke", "scale.envs_per_task=2", "ppo.rollout_steps=8", "scale.eval_episodes=2",
       "policy.hidden_size=16", "policy.critic_hidden=16", "record_rerun=false", "progress_bar=false"]


def _run(args, timeout=240):
    return subprocess.run([sys.executable, "-m", *args], cwd=REPO, env=ENV, capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.slow
def test_outcomes_std_and_an_exported_policy_that_evaluates_like_its_checkpoint(tmp_path):
    run = tmp_path / "run"
    p = _run(["auxdistill.train", *TOY, "scale.total_steps=480", f"hydra.run.dir={run}"])
    assert p.returncode == 0, p.stderr[-2000:]
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    train = [r for r in rows if "train/lr" in r]
    last = train[-1]
    tasks = [k.split("/")[2] for k in last if k.startswith("train/success/")]
    assert tasks  # some episodes ended
    for task in tasks:
        ends = [last[f"train/{k}/{task}"] for k in ("success", "failed", "horizon")]
        assert all(0.0 <= v <= 1.0 for v in ends)
        assert sum(ends) == 1.0  # every toy episode ends by success, failure or its horizon
        for k in ("released", "force", "wrong_pick"):
            assert 0.0 <= last[f"train/{k}/{task}"] <= last[f"train/failed/{task}"]
    # finish rate: of the episodes that picked, the share that succeeded (logged where any picked)
    for r in train:
        for key, value in r.items():
            if key.startswith("train/finish/"):
                task = key.split("/")[2]
                assert value == r[f"train/success/{task}"] / r[f"train/picked/{task}"]
    model = load_checkpoint(run)["model"]
    std = model["log_std"].exp().tolist()
    stds = [last[f"train/action_std/{d}"] for d in (*(f"arm{i}" for i in range(7)), "base_forward", "base_yaw", "grip")]
    assert all(math.isclose(a, b, rel_tol=1e-6) for a, b in zip(stds, std))

    policy = tmp_path / "policy.pt"
    assert export_main([str(run), str(policy)]) == 0
    exported = torch.load(policy, weights_only=False)
    assert "optimizer" not in exported and "runner" not in exported
    assert policy.stat().st_size < (run / "checkpoints" / "last.pt").stat().st_size
    outs = {}
    for name, ckpt in (("full", run), ("export", policy)):
        outs[name] = tmp_path / f"{name}.json"
        e = _run(["auxdistill.evaluate", f"checkpoint={ckpt}", "split=eval", "episodes=3", f"out={outs[name]}"],
                 timeout=120)
        assert e.returncode == 0, e.stderr[-2000:]
    full, export = (json.loads(outs[n].read_text()) for n in ("full", "export"))
    assert full["results"] == export["results"]
    assert export_main([str(tmp_path / "nowhere"), str(policy)]) == 2
